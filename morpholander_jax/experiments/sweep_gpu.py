"""GPU sweep: 4 members (learning rate x velocity weight alpha), 1024 worlds each, the paper's
two-stage curriculum on `even`, batched in one program (curriculum values batch too: see
sweep_cpu.py); compare_sequential also trains each
member alone, so the batched speed-up is measured in the same run. Sized for one 10-minute
command on one GPU (`--set base.ppo.num_timesteps=...` for longer runs)."""
import dataclasses

from morpholander_jax.config import override
from morpholander_jax.evaluate.protocol import Protocol
from morpholander_jax.sweep.spec import SweepConfig
from morpholander_jax.train.config import TrainConfig

BASE = override(TrainConfig(), [
    "env.task.scenario=even",
    "curriculum.hold_fraction=0.1",
    "ppo.num_timesteps=1500000",
    "ppo.num_envs=1024",
    "ppo.batch_size=256",
    "ppo.num_minibatches=16",
    "ppo.unroll_length=20",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=4",
])

SWEEP = SweepConfig(
    base=BASE,
    grid=("ppo.learning_rate=3e-4,1e-3", "env.reward.velocity=0.1,0.4"),
    seeds=1,
    protocol=dataclasses.replace(Protocol(), experiments=("even", "uneven", "relocated"), trials=16, video=False),
    compare_sequential=True,
)
