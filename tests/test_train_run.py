"""Real brax PPO runs on CPU: learning, determinism, and resume after SIGKILL.

One tiny configuration serves determinism and resume (with MORPHOLANDER_JAX_CACHE set, the
persistent compilation cache then compiles it once: tests/conftest.py).
"""
import json
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from conftest import cache_env

from morpholander_jax.config import override
from morpholander_jax.train.checkpoint import Checkpoints
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.logger import read_metrics
from morpholander_jax.train.run import plan, train

TINY = ["ppo.num_envs=8", "ppo.batch_size=8", "ppo.num_minibatches=2", "ppo.unroll_length=10",
        "ppo.num_updates_per_batch=1", "ppo.num_evals=4", "ppo.num_eval_envs=4", "ppo.num_timesteps=960",
        "env.task.episode_s=1.0", "curriculum.hold_fraction=0", "ppo.policy_hidden=(16,)", "ppo.value_hidden=(32,)"]
# Stage 1 (position hold) only: the quickest signal. Measured on 2 CPU cores with this seed:
# eval return -58.9 at step 0 -> -51.1 at 28160 steps; its distance term (the summed distance to
# the hover point) -51.5 -> -42.2. The end-of-episode horizontal error (22.1 -> 24.2 cm, std 5 cm
# over 16 episodes) is too noisy at this size to test.
LEARN = ["ppo.num_envs=32", "ppo.batch_size=32", "ppo.num_minibatches=4", "ppo.unroll_length=10",
         "ppo.num_updates_per_batch=8", "ppo.num_evals=3", "ppo.num_eval_envs=16", "ppo.num_timesteps=28160",
         "env.task.episode_s=2.0", "env.task.start_distance=0.6", "curriculum.hold_fraction=1",
         "ppo.learning_rate=1e-3"]


def _final_params(run):
    ck = Checkpoints(run / "checkpoints")
    step = ck.latest_step()
    state = ck.restore(step)
    ck.close()
    return step, state


@pytest.mark.timeout(1200)
def test_ppo_reward_rises(tmp_path):
    summary = train(override(TrainConfig(), LEARN), tmp_path / "learn", show_progress=False)
    rows = [r for r in read_metrics(tmp_path / "learn" / "metrics.jsonl") if "eval/episode_reward" in r]
    first, last = rows[0]["eval/episode_reward"], rows[-1]["eval/episode_reward"]
    assert last > first + 0.1 * abs(first), (first, last)
    near0, near1 = rows[0]["eval/episode_reward/distance"], rows[-1]["eval/episode_reward/distance"]
    assert near1 > near0 + 0.1 * abs(near0), (near0, near1)
    assert summary["env_steps"] >= 28160
    assert (tmp_path / "learn" / "learning_curve.png").stat().st_size > 0
    assert json.loads((tmp_path / "learn" / "config.json").read_text())["ppo"]["num_envs"] == 32
    assert any((tmp_path / "learn" / "tensorboard").iterdir())


@pytest.mark.timeout(1500)
def test_same_seed_same_parameters(tmp_path):
    """Two runs of one config and seed give identical parameters. Each runs in its own process:
    brax's compiled programs stay mapped in the process that made them, and a full suite that
    trained three times in one process segfaulted in XLA:CPU (memory maps past the kernel's
    65530 limit)."""
    sets = [a for item in TINY for a in ("--set", item)]
    for name in ("a", "b"):
        proc = _cli(tmp_path / name, "--config", "experiments/cpu.py", "--out", str(tmp_path / name), *sets)
        log, _ = proc.communicate(timeout=1200)
        assert proc.returncode == 0, log[-3000:]
    cfg = override(TrainConfig(), TINY)
    step_a, a = _final_params(tmp_path / "a")
    step_b, b = _final_params(tmp_path / "b")
    assert step_a == step_b == sum(s.env_steps(cfg) for s in plan(cfg))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)


def _cli(out, *extra):
    env = cache_env()
    args = [sys.executable, "-m", "morpholander_jax", "train", "--no-progress", *extra]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.timeout(1500)
def test_resume_after_sigkill(tmp_path):
    out = tmp_path / "run"
    sets = [a for item in TINY for a in ("--set", item)]
    proc = _cli(out, "--config", "experiments/cpu.py", "--out", str(out), *sets)
    ckdir = out / "checkpoints"
    deadline = time.time() + 1200
    while time.time() < deadline and proc.poll() is None:
        if ckdir.exists() and [p for p in ckdir.iterdir() if p.name.isdigit()]:
            break
        time.sleep(0.5)
    assert proc.poll() is None, proc.stdout.read()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = Checkpoints(ckdir).steps()
    assert first and not (out / "final.json").exists()

    resumed = _cli(out, "--resume", str(out))
    log, _ = resumed.communicate(timeout=1200)
    assert resumed.returncode == 0, log
    cfg = override(TrainConfig(), TINY)
    ck = Checkpoints(ckdir)
    steps = ck.steps()
    total = sum(s.env_steps(cfg) for s in plan(cfg))
    assert steps[-1] == total and steps[0] >= first[0] and len(steps) >= 2
    for s in steps:  # every checkpoint restores, with a consistent position in the plan
        state, meta = ck.restore(s), ck.meta(s)
        assert meta["env_steps"] == s and meta["stage_epoch"] >= 1
        assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(state["params"]))
    # the optimizer state continued: Adam's step count equals the training steps done
    counts = [int(np.asarray(x).max()) for x in jax.tree.leaves(ck.restore(steps[-1])["optimizer_state"])
              if np.asarray(x).dtype == np.int32 and np.asarray(x).ndim == 0]
    p = cfg.ppo
    assert counts and max(counts) == total // p.env_steps_per_training_step * p.num_updates_per_batch * p.num_minibatches
    rows = read_metrics(out / "metrics.jsonl")
    assert rows[-1]["step"] == total and json.loads((out / "final.json").read_text())["env_steps"] == total
