"""`make train` on a GPU: one policy for all three experiments, with the paper's two-stage
curriculum (position hold, then position set and land), 2048 worlds.

- `env.task.scenario=mix`: every third world is rough (`uneven`); the flat ones draw `even` or
  `relocated` at each reset, so one batch trains every scenario.
- Reward and start curriculum: the defaults (envs/config.py, docs/training.md).
- The policy mirrored in x (`ppo.policy_mirror`): every approach of the paper's layout comes
  from +x, and a plain MLP keeps a push toward +x above the pad (`relocated` 1.94 cm against
  0.81 cm mirrored). Discount 0.99: at the CPU's 0.97 a landing 0.5 s later is worth half of
  one now, and the followers set down sliding; at 0.99 they line up first (`even` 2.39 -> 1.15
  cm, `uneven` 2.70 -> 1.49 cm), learning about a million env steps later (docs/decisions.md).
- Sizing: 2048 worlds, 10-step unrolls, 256 x 16 minibatches (40960 env steps per training
  step), 4 passes, lr 1e-3; 10M env steps, an evaluation and checkpoint every 1M.
"""
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig

CONFIG = override(TrainConfig(), [
    "env.task.scenario=mix",
    "curriculum.hold_fraction=0.1",
    "ppo.num_timesteps=10000000",
    "ppo.num_envs=2048",
    "ppo.batch_size=256",
    "ppo.num_minibatches=16",
    "ppo.unroll_length=10",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=11",
    "ppo.num_eval_envs=256",
    "ppo.learning_rate=1e-3",
    "ppo.policy_mirror=x",
    "ppo.discounting=0.99",
    "keep_checkpoints=11",
])
