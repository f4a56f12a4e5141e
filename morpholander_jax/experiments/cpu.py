"""`make train` on a CPU: the `even` scenario, sized to finish in about 10 minutes on 2 cores.

One curriculum stage (land): on 2 cores each extra stage costs another ~2.5 min of compilation.
Few worlds and short unrolls: the CPU's env steps are the scarce resource, so each PPO training
step takes 1280 of them (200 training steps in the run, against 16 with 128 worlds x 20 steps),
which learned faster on both seeds tried (docs/training.md). 256k env steps took 597 s on 2
cores, compilation included (docs/training.md).
"""
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig

CONFIG = override(TrainConfig(), [
    "env.task.scenario=even",
    "curriculum.hold_fraction=0",
    "ppo.num_timesteps=256000",
    "ppo.num_envs=32",
    "ppo.batch_size=32",
    "ppo.num_minibatches=4",
    "ppo.unroll_length=10",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=5",
    "ppo.num_eval_envs=16",
    "ppo.learning_rate=1e-3",
])
