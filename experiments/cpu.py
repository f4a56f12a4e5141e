"""`make train` on a CPU: the `even` scenario, sized to finish in about 15 minutes on 2 cores.

One curriculum stage (land): on 2 cores each extra stage costs another ~2.5 min of compilation.
"""
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig

CONFIG = override(TrainConfig(), [
    "env.task.scenario=even",
    "curriculum.hold_fraction=0",
    "ppo.num_timesteps=160000",
    "ppo.num_envs=128",
    "ppo.batch_size=128",
    "ppo.num_minibatches=4",
    "ppo.unroll_length=20",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=5",
    "ppo.num_eval_envs=16",
    "ppo.learning_rate=3e-4",
])
