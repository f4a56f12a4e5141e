"""`train` runs on CPU, all of one small configuration: PPO improves the return, the run
folder, one compile per program, best and latest checkpoints, a finished run left alone, and
SIGKILL + resume continuing exactly.

One uninterrupted run (`run_a`, in this process) is the reference, and the one learning run of
the suite. The kill test resumes a copy cut back to an early checkpoint in a subprocess, kills
that process after its next checkpoint, and finishes the run in this process, whose programs are
compiled already.
"""
import json
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from conftest import cache_env

from morpholander_jax.config import override
from morpholander_jax.policy_numpy import NumpyPolicy
from morpholander_jax.train import run as train_run
from morpholander_jax.train.checkpoint import Checkpoints, rank
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.logger import read_metrics
from morpholander_jax.train.plan import eval_steps, plan

# Stage 1 (position hold), 32 worlds, 2 s episodes: 22 PPO training steps of 1280 env steps
# (28160 in all), an evaluation on 16 worlds after each of 11 intervals of 2 steps. Measured on
# 2 CPU cores (docs/training.md, the equivalence table), seeds 0 / 1 / 2: the evaluation return
# rose by 6 / 51 / 10 % of its initial value; seed 1 (from -83 to -41, its distance term from
# -57 to -34) leaves the widest margin to a learner that is broken.
LEARN = ["ppo.num_envs=32", "ppo.batch_size=32", "ppo.num_minibatches=4", "ppo.unroll_length=10",
         "ppo.num_updates_per_batch=8", "ppo.num_evals=12", "ppo.num_eval_envs=16", "ppo.num_timesteps=28160",
         "env.task.episode_s=2.0", "env.task.start_distance=0.6", "curriculum.hold_fraction=1",
         "ppo.learning_rate=1e-3", "seed=1", "keep_checkpoints=12"]
CFG = override(TrainConfig(), LEARN)
STEPS = [0] + [s for _, s in eval_steps(CFG, plan(CFG))]
SETS = [a for item in LEARN for a in ("--set", item)]


def _cli(*args):
    return subprocess.Popen([sys.executable, "-m", "morpholander_jax", "train", "--no-progress", *args],
                            env=cache_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _files(run):
    """path -> (size, mtime) of everything in a run folder."""
    return {str(p.relative_to(run)): (p.stat().st_size, p.stat().st_mtime_ns) for p in run.rglob("*") if p.is_file()}


def _state(run, step):
    ck = Checkpoints(run / "checkpoints")
    try:
        return ck.restore(step)
    finally:
        ck.close()


def _same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


@pytest.fixture(scope="module")
def run_a(tmp_path_factory):
    """The reference run, with the backend compiles it caused and when each interval ended."""
    out = tmp_path_factory.mktemp("a") / "run"
    compiles, intervals = [], []

    def on_duration(event, duration, fun_name="", **_):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append((time.perf_counter(), fun_name, duration))

    original = train_run.run_interval

    def timed(*args, **kwargs):
        result = original(*args, **kwargs)
        intervals.append(time.perf_counter())
        return result

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    train_run.run_interval = timed
    try:
        summary = train_run.train(CFG, out, show_progress=False)
    finally:
        train_run.run_interval = original
        jax.monitoring.unregister_event_duration_listener(on_duration)
    return out, summary, compiles, intervals


@pytest.mark.timeout(1800)  # the first test takes the fixture's compiles
def test_run_folder_holds_config_metrics_checkpoints_and_summary(run_a):
    out, summary, _, _ = run_a
    rows = read_metrics(out / "metrics.jsonl")
    assert [r["step"] for r in rows] == STEPS  # one row per evaluation, the initial one included
    for key in ("eval/episode_reward", "eval/episode_landing_error_cm", "eval/episode_crash",
                "eval/episode_landed_fraction", "eval/episode_reward/distance", "eval/landing_score_cm",
                "eval/episode_reward_std", "eval/avg_episode_length"):
        assert all(np.isfinite(r[key]) for r in rows), key
    assert "training/sps" not in rows[0] and all(r["training/sps"] > 0 and "training/total_loss" in r
                                                 and "episode/sum_reward" in r for r in rows[1:])
    assert all(a["wall_s"] < b["wall_s"] for a, b in zip(rows, rows[1:]))
    assert summary["env_steps"] == STEPS[-1] == json.loads((out / "final.json").read_text())["env_steps"]
    assert summary["final_metrics"]["eval/episode_reward"] == rows[-1]["eval/episode_reward"]
    assert json.loads((out / "config.json").read_text())["ppo"]["num_envs"] == 32
    assert (out / "learning_curve.png").stat().st_size > 0 and any((out / "tensorboard").iterdir())
    ck = Checkpoints(out / "checkpoints")
    assert ck.steps() == STEPS
    meta = ck.meta(STEPS[-1])
    assert meta["evals_done"] == len(STEPS) - 1 and meta["env_saved"] and meta["wall_s"] > 0
    counts = [int(np.asarray(x).max()) for x in jax.tree.leaves(ck.restore(STEPS[-1])["optimizer_state"])
              if np.asarray(x).dtype == np.int32 and np.asarray(x).ndim == 0]
    p = CFG.ppo  # adam's step count: every minibatch of every training step
    assert max(counts) == STEPS[-1] // p.env_steps_per_training_step * p.num_updates_per_batch * p.num_minibatches
    ck.close()


def test_ppo_return_rises(run_a):
    """The one learning smoke test: stage 1 (position hold) improves within 28k env steps."""
    out, summary, _, _ = run_a
    rows = read_metrics(out / "metrics.jsonl")
    assert len(rows) == 12 and summary["env_steps"] >= 28160
    first, last = rows[0]["eval/episode_reward"], rows[-1]["eval/episode_reward"]
    assert last > first + 0.2 * abs(first), (first, last)
    near0, near1 = rows[0]["eval/episode_reward/distance"], rows[-1]["eval/episode_reward/distance"]
    assert near1 > near0 + 0.2 * abs(near0), (near0, near1)


def test_every_program_compiles_once(run_a):
    """init, reset, epoch and evaluation compile before the first interval ends; nothing after."""
    _, _, compiles, intervals = run_a
    assert len(intervals) == len(STEPS) - 1
    late = [(name, d) for t, name, d in compiles if t > intervals[0]]
    assert not late, late
    assert sum(d for _, _, d in compiles) > 1.0  # the listener saw the compiles


def test_best_checkpoint_is_the_best_evaluation(run_a):
    out, _, _, _ = run_a
    rows = read_metrics(out / "metrics.jsonl")
    ranked = [(rank({"stage": 0, "eval": {"landed_fraction": r["eval/episode_landed_fraction"],
                                          "landing_score_cm": r["eval/landing_score_cm"]}}), r["step"]) for r in rows]
    ck = Checkpoints(out / "checkpoints")
    assert ck.best_step() == max(ranked)[1]
    ck.close()


def test_export_takes_best_by_default_and_says_so(run_a, tmp_path):
    out, _, _, _ = run_a
    best = Checkpoints(out / "checkpoints").best_step()
    for extra, step, said in (([], best, f"best of {len(STEPS)} by evaluation"), (["--checkpoint", "latest"], STEPS[-1], "latest"),
                              (["--checkpoint", str(STEPS[1])], STEPS[1], f"step {STEPS[1]}")):
        npz = tmp_path / f"p{step}.npz"
        done = subprocess.run([sys.executable, "-m", "morpholander_jax", "export", "--run", str(out), "--out", str(npz),
                               "--no-onnx", *extra], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert f"(checkpoint {step}: {said}" in done.stdout
        assert NumpyPolicy.load(npz).header["source"]["checkpoint"] == step


def test_resume_of_a_finished_run_changes_nothing(run_a):
    out, summary, _, _ = run_a
    before = _files(out)
    done = _cli("--resume", str(out))
    log, _ = done.communicate(timeout=300)
    assert done.returncode == 0, log
    assert f"finished already at {STEPS[-1]} env steps" in log
    assert train_run.train(CFG, out, resume=True, show_progress=False) == json.loads((out / "final.json").read_text())
    assert _files(out) == before


@pytest.mark.timeout(2700)
def test_sigkill_then_resume_continues_exactly(run_a, tmp_path):
    """A copy of the run cut back to its checkpoint at STEPS[1] (with the row of STEPS[2] logged
    but not checkpointed, as a kill between the two leaves it) resumes in a subprocess, which is
    SIGKILLed once it saved STEPS[3]; this process finishes it. Each checkpoint equals the
    uninterrupted run's bit for bit, every evaluation has one row, and wall_s adds up."""
    out_a, summary_a, _, _ = run_a
    out = tmp_path / "b"
    shutil.copytree(out_a, out)
    ck = Checkpoints(out / "checkpoints")
    for s in STEPS[2:]:
        ck._manager.delete(s)
    ck.close()
    (out / "final.json").unlink()
    rows_a = read_metrics(out_a / "metrics.jsonl")
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows_a[:3]))

    proc = _cli("--resume", str(out))
    deadline = time.time() + 2400
    while time.time() < deadline and proc.poll() is None and not (out / "checkpoints" / str(STEPS[3])).exists():
        time.sleep(0.1)
    assert proc.poll() is None, proc.stdout.read()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    log = proc.stdout.read()
    assert "compiling the training epoch (hold)" in log  # the phases are told apart
    assert not (out / "final.json").exists()
    for s in STEPS[:4]:  # the other process computed what this one did
        assert _same(_state(out, s), _state(out_a, s)), s

    summary = train_run.train(CFG, out, resume=True, show_progress=False)
    assert _same(_state(out, STEPS[-1]), _state(out_a, STEPS[-1]))
    rows = read_metrics(out / "metrics.jsonl")
    assert [r["step"] for r in rows] == STEPS
    for r, ra in zip(rows, rows_a):
        assert {k: v for k, v in r.items() if k.startswith("eval/episode")} == \
            {k: v for k, v in ra.items() if k.startswith("eval/episode")}
        assert r.get("training/total_loss") == ra.get("training/total_loss")
    ck = Checkpoints(out / "checkpoints")
    assert summary["wall_s"] >= ck.meta(STEPS[3])["wall_s"] > ck.meta(STEPS[1])["wall_s"]
    ck.close()
    assert all(a["wall_s"] < b["wall_s"] for a, b in zip(rows, rows[1:]))
    assert summary["final_metrics"]["eval/episode_reward"] == summary_a["final_metrics"]["eval/episode_reward"]
