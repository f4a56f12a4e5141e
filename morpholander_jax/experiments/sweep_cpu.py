"""`make sweep` on a CPU: 4 members (learning rate x velocity weight alpha) on `even`, batched in
one program, each evaluated on 8 held-out `even` trials. About 15 minutes on 2 cores.
Sized like `cpu.py` (32 worlds, unroll 10): many small PPO training steps, 64 per member."""
import dataclasses

from morpholander_jax.config import override
from morpholander_jax.evaluate.protocol import Protocol
from morpholander_jax.sweep.spec import SweepConfig
from morpholander_jax.train.config import TrainConfig

BASE = override(TrainConfig(), [
    "env.task.scenario=even",
    "curriculum.hold_fraction=0",
    "ppo.num_timesteps=80000",
    "ppo.num_envs=32",
    "ppo.batch_size=32",
    "ppo.num_minibatches=4",
    "ppo.unroll_length=10",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=3",
])

SWEEP = SweepConfig(
    base=BASE,
    grid=("ppo.learning_rate=3e-4,1e-3", "env.reward.velocity=0.1,0.4"),
    seeds=1,
    protocol=dataclasses.replace(Protocol(), experiments=("even",), trials=8, video=False),
)
