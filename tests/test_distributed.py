"""Data-parallel training over several devices: up-front checks, and a two-device CPU run
(XLA_FLAGS=--xla_force_host_platform_device_count=2) against the one-device run."""
import json
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest
from conftest import cache_env

from morpholander_jax.config import ConfigError, override, validate
from morpholander_jax.train.checkpoint import Checkpoints
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.logger import read_metrics

ROOT = pathlib.Path(__file__).parent.parent
TWO = cache_env(XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")

CHECK = """
import sys
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.run import check_devices
import jax
assert jax.local_device_count() == 2
for sets in (["ppo.num_envs=9", "ppo.batch_size=18", "ppo.num_minibatches=1"],
             ["ppo.num_envs=8", "ppo.batch_size=3", "ppo.num_minibatches=8"]):
    try:
        check_devices(override(TrainConfig(), sets))
    except ValueError as e:
        print(e)
print(check_devices(override(TrainConfig(), ["ppo.num_envs=8", "ppo.batch_size=4", "ppo.num_minibatches=2"])))
print(check_devices(override(TrainConfig(), ["ppo.num_envs=9", "ppo.batch_size=9", "ppo.num_minibatches=1",
                                             "ppo.max_devices_per_host=1"])))
"""


def test_worlds_and_batches_must_split_over_devices():
    out = subprocess.run([sys.executable, "-c", CHECK], env=TWO, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.strip() and "warp" not in ln]  # mjx notes a missing warp
    assert lines[0].startswith("ppo.num_envs = 9 must be a multiple of the 2 devices")
    assert lines[1].startswith("ppo.batch_size = 3 must be a multiple of the 2 devices")
    assert lines[2:] == ["2", "1"]


def test_distributed_config_is_validated():
    with pytest.raises(ConfigError, match="coordinator_address"):
        validate(override(TrainConfig(), ["distributed.enabled=true"]))
    with pytest.raises(ConfigError, match="process_id"):
        validate(override(TrainConfig(), ["distributed.enabled=true", "distributed.coordinator_address=h:1234",
                                          "distributed.num_processes=2", "distributed.process_id=2"]))


# test_train_run.LEARN (stage 1 only), which learns on one device: eval return -58.9 -> -48.3
SMALL = ["ppo.num_envs=32", "ppo.batch_size=32", "ppo.num_minibatches=4", "ppo.unroll_length=10",
         "ppo.num_updates_per_batch=8", "ppo.num_evals=3", "ppo.num_eval_envs=16", "ppo.num_timesteps=28160",
         "env.task.episode_s=2.0", "env.task.start_distance=0.6", "curriculum.hold_fraction=1",
         "ppo.learning_rate=1e-3"]


def _train(out, devices):
    env = TWO if devices == 2 else cache_env(JAX_PLATFORMS="cpu")
    args = [sys.executable, "-m", "morpholander_jax", "train", "--config", "cpu", "--out", str(out),
            "--no-progress"] + [a for s in SMALL for a in ("--set", s)]
    done = subprocess.run(args, env=env, cwd=ROOT, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-3000:]
    return read_metrics(out / "metrics.jsonl")


@pytest.mark.slow
@pytest.mark.timeout(3000)
def test_two_devices_learn_like_one(tmp_path):
    one = _train(tmp_path / "one", 1)
    two = _train(tmp_path / "two", 2)
    ev1 = [r["eval/episode_reward"] for r in one if "eval/episode_reward" in r]
    ev2 = [r["eval/episode_reward"] for r in two if "eval/episode_reward" in r]
    assert len(ev1) == len(ev2) == 3
    assert ev1[-1] > ev1[0] and ev2[-1] > ev2[0]  # both learn
    assert abs(ev2[-1] - ev1[-1]) < 0.25 * abs(ev1[0])  # like one device, within noise
    c1, c2 = Checkpoints(tmp_path / "one" / "checkpoints"), Checkpoints(tmp_path / "two" / "checkpoints")
    assert c1.steps() == c2.steps()
    s1, s2 = c1.restore(c1.latest_step()), c2.restore(c2.latest_step())
    assert jax.tree.structure(s1) == jax.tree.structure(s2)
    assert all(np.shape(a) == np.shape(b) for a, b in zip(jax.tree.leaves(s1), jax.tree.leaves(s2)))
    print(json.dumps({"one": ev1, "two": ev2, "sps_one": [r.get("training/sps") for r in one],
                      "sps_two": [r.get("training/sps") for r in two]}))
