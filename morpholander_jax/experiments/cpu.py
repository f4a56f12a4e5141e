"""`make train` on a CPU: the scenario mix, sized for 2 cores (its time on two CPU models:
docs/training.md).

`mix` trains all three of the protocol's experiments in one batch (every third world rough and
`uneven`, the flat ones `even` or `relocated` at each reset): on seed 0 it landed nearer the
centre on `even` than training on `even` alone (docs/decisions.md).

The policy anchored (`ppo.policy_anchor`): no horizontal set-point where a follower is
horizontally on its target and still. A plain MLP trained from the paper's layout keeps a push
toward +x right above its pad, which drifts `relocated` followers 3-9 cm; anchored, seeds 0-2
land and crash less (docs/decisions.md).

The policy evaluated, kept as best and exported is the moving average of the trained
policy's weights (`ppo.policy_ema=0.97`, about the last 33 training steps): the trained policy
swings between landing and crashing from one training step to the next, and on seeds 0-2 the
average lands more followers with fewer crashes (docs/decisions.md).

One curriculum stage (land; 30 % of its episodes start hovering near the pad,
`env.task.air_start_fraction` of the `even` and `uneven` ones). Every stage runs in one compiled program, so a hold stage
would cost no compilation; `make sweep` compares hold stages and air-start schedules. Few
worlds and short unrolls: the CPU's env steps are the scarce resource, so each PPO training step
takes 1280 of them (300 training steps in the run), which learned faster than larger batches
(docs/decisions.md). The trainer shards the worlds over one XLA CPU device per core
(`python -m morpholander_jax` sets JAX_NUM_CPU_DEVICES): `mix` is slower than `even` alone (the rough
worlds' terrain contacts cost most).
"""
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig

CONFIG = override(TrainConfig(), [
    "env.task.scenario=mix",
    "curriculum.hold_fraction=0",
    "ppo.num_timesteps=384000",
    "ppo.num_envs=32",
    "ppo.batch_size=32",
    "ppo.num_minibatches=4",
    "ppo.unroll_length=10",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=5",
    "ppo.num_eval_envs=16",
    "ppo.learning_rate=1e-3",
    "ppo.policy_anchor=true",
    "ppo.policy_ema=0.97",
])
