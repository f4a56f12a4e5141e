"""The one PPO learning smoke test: stage 1 (position hold) improves within 28k env steps.

Measured on 2 CPU cores (docs/training.md, the equivalence table), seeds 0 / 1 / 2: the return
on the run's 16 evaluation episodes rose by 6 / 51 / 10 % of its initial value; seed 1 (from -83
to -41, its distance term from -57 to -34) leaves the widest margin to a learner that is broken.
"""
import pytest

from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.logger import read_metrics
from morpholander_jax.train.run import train

LEARN = ["ppo.num_envs=32", "ppo.batch_size=32", "ppo.num_minibatches=4", "ppo.unroll_length=10",
         "ppo.num_updates_per_batch=8", "ppo.num_evals=3", "ppo.num_eval_envs=16", "ppo.num_timesteps=28160",
         "env.task.episode_s=2.0", "env.task.start_distance=0.6", "curriculum.hold_fraction=1",
         "ppo.learning_rate=1e-3", "seed=1"]


@pytest.mark.timeout(2400)
def test_ppo_return_rises(tmp_path):
    summary = train(override(TrainConfig(), LEARN), tmp_path / "learn", show_progress=False)
    rows = read_metrics(tmp_path / "learn" / "metrics.jsonl")
    assert len(rows) == 3 and summary["env_steps"] >= 28160
    first, last = rows[0]["eval/episode_reward"], rows[-1]["eval/episode_reward"]
    assert last > first + 0.2 * abs(first), (first, last)
    near0, near1 = rows[0]["eval/episode_reward/distance"], rows[-1]["eval/episode_reward/distance"]
    assert near1 > near0 + 0.2 * abs(near0), (near0, near1)
