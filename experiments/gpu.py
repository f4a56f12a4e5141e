"""GPU size: the full landing task on `even` with the paper's two-stage
curriculum (position hold, then position set and land), thousands of worlds."""
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig

CONFIG = override(TrainConfig(), [
    "env.task.scenario=even",
    "curriculum.hold_fraction=0.1",
    "ppo.num_timesteps=50000000",
    "ppo.num_envs=4096",
    "ppo.batch_size=512",
    "ppo.num_minibatches=32",
    "ppo.unroll_length=20",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=11",
    "ppo.num_eval_envs=512",
    "ppo.learning_rate=3e-4",
])
