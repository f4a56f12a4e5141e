"""`make sweep` on a CPU: 4 members over the curriculum on `even`, batched in one program, each
evaluated on 8 held-out `even` trials (the paper's protocol: landed, shift, crashes).

The grid is how the curriculum starts and grows: a hold stage for the first 0 or 20 % of the env
steps (`curriculum.hold_fraction`), crossed with the share of air starts staying at `cpu.py`'s
0.3 or falling from it to none over the land stage (`curriculum.air_start_fraction_change`). The
member with 0 and 0 trains `make train`'s curriculum. Every curriculum value is traced per
member, so the four share one compiled program (docs/sweep.md). Sized like `cpu.py` (32 worlds,
unroll 10): 50 PPO training steps per member, a row of its learning curve every 10. Sized for
15 minutes on 2 cores: the earlier 82k-step sweep of this size took 906 s (docs/sweep.md), so
64k leave room for the evaluation.
"""
import dataclasses

from morpholander_jax.config import override
from morpholander_jax.evaluate.protocol import Protocol
from morpholander_jax.sweep.spec import SweepConfig
from morpholander_jax.train.config import TrainConfig

BASE = override(TrainConfig(), [
    "env.task.scenario=even",
    "env.task.air_start_fraction=0.3",
    "ppo.num_timesteps=64000",
    "ppo.num_envs=32",
    "ppo.batch_size=32",
    "ppo.num_minibatches=4",
    "ppo.unroll_length=10",
    "ppo.num_updates_per_batch=4",
    "ppo.num_evals=6",
    "ppo.learning_rate=1e-3",
])

SWEEP = SweepConfig(
    base=BASE,
    grid=("curriculum.hold_fraction=0,0.2", "curriculum.air_start_fraction_change=0,-0.3"),
    seeds=1,
    protocol=dataclasses.replace(Protocol(), experiments=("even",), trials=8, video=False),
)
