"""Real brax PPO runs on CPU: learning, determinism, and resume after SIGKILL.

One tiny configuration serves determinism and resume, in one test (with MORPHOLANDER_JAX_CACHE
set, the persistent compilation cache then compiles it once: tests/conftest.py).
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
from morpholander_jax.train.logger import RunLogger, read_metrics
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


@pytest.mark.timeout(1200)
def test_ppo_reward_rises(tmp_path, monkeypatch):
    """Learning, and no recompiles: one compile of the training epoch and of the evaluation
    rollout (brax compiled each twice before train/state_hook.py gave their inputs one layout)."""
    logged, compiles = [], []
    log = RunLogger.log
    monkeypatch.setattr(RunLogger, "log", lambda self, *a, **k: logged.append(time.perf_counter()) or log(self, *a, **k))

    def on_duration(event, duration, fun_name="", **_):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append((time.perf_counter(), fun_name, duration))

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    try:
        summary = train(override(TrainConfig(), LEARN), tmp_path / "learn", show_progress=False)
    finally:
        jax.monitoring.unregister_event_duration_listener(on_duration)
    assert len(logged) == 3  # step 0, then two epochs
    assert max((d for t, _, d in compiles if t > logged[1]), default=0.0) < 5.0, compiles  # epoch two compiles nothing
    assert sum("generate_eval_unroll" in name for _, name, _ in compiles) == 1, compiles
    rows = [r for r in read_metrics(tmp_path / "learn" / "metrics.jsonl") if "eval/episode_reward" in r]
    first, last = rows[0]["eval/episode_reward"], rows[-1]["eval/episode_reward"]
    assert last > first + 0.1 * abs(first), (first, last)
    near0, near1 = rows[0]["eval/episode_reward/distance"], rows[-1]["eval/episode_reward/distance"]
    assert near1 > near0 + 0.1 * abs(near0), (near0, near1)
    assert summary["env_steps"] >= 28160
    assert (tmp_path / "learn" / "learning_curve.png").stat().st_size > 0
    assert json.loads((tmp_path / "learn" / "config.json").read_text())["ppo"]["num_envs"] == 32
    assert any((tmp_path / "learn" / "tensorboard").iterdir())


def _cli(out, *extra):
    env = cache_env()
    args = [sys.executable, "-m", "morpholander_jax", "train", "--no-progress", *extra]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.timeout(1800)
def test_same_seed_same_parameters_and_resume_after_sigkill(tmp_path):
    """Two processes train one config and seed at once (the machine's two cores): run `a` to the
    end, run `b` until its first checkpoint, then SIGKILL and `--resume`. Determinism: both wrote
    the same parameters, normaliser and optimizer state at that step. Resume: `b` continues from
    its checkpoint to the end, and every checkpoint restores. (brax's compiled programs stay
    mapped in the process that made them, and a suite that trained three times in one process
    segfaulted in XLA:CPU, so each run has its own process.)"""
    sets = [a for item in TINY for a in ("--set", item)]
    a_out, out = tmp_path / "a", tmp_path / "b"
    run_a = _cli(a_out, "--config", "cpu", "--out", str(a_out), *sets)
    proc = _cli(out, "--config", "cpu", "--out", str(out), *sets)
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
    log_a, _ = run_a.communicate(timeout=1200)
    assert run_a.returncode == 0, log_a[-3000:]

    cfg = override(TrainConfig(), TINY)
    total = sum(s.env_steps(cfg) for s in plan(cfg))
    ck_a, ck = Checkpoints(a_out / "checkpoints"), Checkpoints(ckdir)
    assert ck_a.latest_step() == total
    for x, y in zip(jax.tree.leaves(ck_a.restore(first[0])), jax.tree.leaves(ck.restore(first[0]))):
        np.testing.assert_array_equal(x, y)
    ck_a.close()

    steps = ck.steps()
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
    # only the run's first row is brax's step-0 evaluation: the resumed process's one (of fresh
    # parameters, not the restored ones) is not logged
    assert "training/sps" not in rows[0] and all("training/sps" in r for r in rows[1:])
