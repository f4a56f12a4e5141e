"""GPU sweep: 4 members over the curriculum (hold stage for 0 or 10 % of the env steps x air
starts kept at 30 % or falling to none over the land stage), 1024 worlds each on the scenario
mix, batched in one program (every curriculum value is traced per member: docs/sweep.md);
compare_sequential also trains each member alone, so the batched speed-up is measured in the
same run. Sized for one 10-minute
command on one GPU (`--set base.ppo.num_timesteps=...` for longer runs)."""
import dataclasses

from morpholander_jax.config import override
from morpholander_jax.evaluate.protocol import Protocol
from morpholander_jax.sweep.spec import SweepConfig
from morpholander_jax.train.config import TrainConfig

BASE = override(TrainConfig(), [
    "env.task.scenario=mix",
    "env.task.air_start_fraction=0.3",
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
    grid=("curriculum.hold_fraction=0,0.1", "curriculum.air_start_fraction_change=0,-0.3"),
    seeds=1,
    protocol=dataclasses.replace(Protocol(), experiments=("even", "uneven", "relocated"), trials=16, video=False),
    compare_sequential=True,
)
