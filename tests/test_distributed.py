"""Data-parallel training over several devices: up-front checks, and two CPU devices
(JAX_NUM_CPU_DEVICES=2, in subprocesses) against one."""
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
TWO = cache_env(JAX_NUM_CPU_DEVICES="2", JAX_PLATFORMS="cpu")

CHECK = """
from morpholander_jax.config import override
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.devices import check_devices
import jax
assert jax.local_device_count() == 2
for sets in (["ppo.num_envs=9", "ppo.batch_size=18", "ppo.num_minibatches=1"],
             ["ppo.num_envs=8", "ppo.batch_size=3", "ppo.num_minibatches=8"],
             ["ppo.num_envs=8", "ppo.batch_size=4", "ppo.num_minibatches=2", "ppo.num_eval_envs=5"]):
    try:
        check_devices(override(TrainConfig(), sets + ["ppo.max_devices_per_host=2"]))
    except ValueError as e:
        print(e)
    print(check_devices(override(TrainConfig(), sets)))  # 0: the most devices that split evenly
print(check_devices(override(TrainConfig(), ["ppo.num_envs=8", "ppo.batch_size=4", "ppo.num_minibatches=2"])))
print(check_devices(override(TrainConfig(), ["ppo.num_envs=9", "ppo.batch_size=9", "ppo.num_minibatches=1",
                                             "ppo.num_eval_envs=5", "ppo.max_devices_per_host=1"])))
"""


def test_worlds_and_batches_must_split_over_devices():
    out = subprocess.run([sys.executable, "-c", CHECK], env=TWO, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.strip() and "warp" not in ln]  # mjx notes a missing warp
    assert lines[0].startswith("ppo.num_envs = 9 must be a multiple of the 2 devices") and lines[1] == "1"
    assert lines[2].startswith("ppo.batch_size = 3 must be a multiple of the 2 devices") and lines[3] == "1"
    assert lines[4].startswith("ppo.num_eval_envs = 5 must be a multiple of the 2 devices") and lines[5] == "1"
    assert lines[6:] == ["2", "1"]


def test_distributed_config_is_validated():
    with pytest.raises(ConfigError, match="coordinator_address"):
        validate(override(TrainConfig(), ["distributed.enabled=true"]))
    with pytest.raises(ConfigError, match="process_id"):
        validate(override(TrainConfig(), ["distributed.enabled=true", "distributed.coordinator_address=h:1234",
                                          "distributed.num_processes=2", "distributed.process_id=2"]))


# Stage 1 (position hold) of 16 worlds: it learns within 4 intervals of 4 training steps.
SMALL = ["ppo.num_envs=16", "ppo.batch_size=16", "ppo.num_minibatches=4", "ppo.unroll_length=10",
         "ppo.num_updates_per_batch=4", "ppo.num_evals=5", "ppo.num_eval_envs=16", "ppo.num_timesteps=10240",
         "env.task.episode_s=2.0", "env.task.start_distance=0.6", "curriculum.hold_fraction=1",
         "ppo.learning_rate=1e-3", "ppo.policy_hidden=(32, 32)", "ppo.value_hidden=(64, 64)"]


def _train(out, env):
    args = [sys.executable, "-m", "morpholander_jax", "train", "--config", "cpu", "--out", str(out),
            "--no-progress"] + [a for s in SMALL for a in ("--set", s)]
    return subprocess.Popen(args, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow
@pytest.mark.timeout(3000)
def test_two_devices_learn_like_one(tmp_path):
    """Both at once (a core each): the same evaluation worlds, the world axis split in two."""
    procs = {n: _train(tmp_path / str(n), env) for n, env in ((1, cache_env(JAX_PLATFORMS="cpu")), (2, TWO))}
    for proc in procs.values():
        log, _ = proc.communicate(timeout=2800)
        assert proc.returncode == 0, log[-3000:]
    rows = {n: read_metrics(tmp_path / str(n) / "metrics.jsonl") for n in procs}
    ev = {n: [r["eval/episode_reward"] for r in rows[n]] for n in procs}
    assert ev[1][0] == pytest.approx(ev[2][0], rel=1e-4)  # one initial policy, the same worlds
    assert ev[1][-1] > ev[1][0] and ev[2][-1] > ev[2][0]  # both learn
    assert abs(ev[2][-1] - ev[1][-1]) < 0.25 * abs(ev[1][0])  # alike, within noise
    assert json.loads((tmp_path / "2" / "final.json").read_text())["devices"] == 2
    c1, c2 = Checkpoints(tmp_path / "1" / "checkpoints"), Checkpoints(tmp_path / "2" / "checkpoints")
    assert c1.steps() == c2.steps()
    s1, s2 = c1.restore(c1.latest_step()), c2.restore(c2.latest_step())
    assert jax.tree.structure(s1) == jax.tree.structure(s2)
    assert all(np.shape(a) == np.shape(b) for a, b in zip(jax.tree.leaves(s1), jax.tree.leaves(s2)))
    print(json.dumps({"one": ev[1], "two": ev[2], "sps_one": [r.get("training/sps") for r in rows[1]],
                      "sps_two": [r.get("training/sps") for r in rows[2]]}))
