"""GPU size: the full landing task on `even` with the paper's two-stage curriculum (position
hold, then position set and land), thousands of worlds.

The sizing (2048 worlds, 10-step unrolls, 256 x 16 minibatches, lr 1e-3) is the one measured on
an H200 in session 13: with `curriculum.hold_fraction=0` it reached 8.1 cm training error and
81 % of followers landed after 10M env steps (425 s, 4.5e4 env steps/s; README)."""
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig

CONFIG = override(TrainConfig(), [
    "env.task.scenario=even",
    "curriculum.hold_fraction=0.1",
    "ppo.num_timesteps=50000000",
    "ppo.num_envs=2048",
    "ppo.batch_size=256",
    "ppo.num_minibatches=16",
    "ppo.unroll_length=10",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=11",
    "ppo.num_eval_envs=256",
    "ppo.learning_rate=1e-3",
])
