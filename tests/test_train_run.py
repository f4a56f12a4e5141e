"""`train` runs on CPU, all of one small configuration: PPO improves the return, the run
folder, one compile per program, best and latest checkpoints, a finished run left alone, and
the run folder under faults: SIGKILL (between checkpoints, inside a checkpoint write, inside an
epoch) + resume continuing exactly, checkpoints that do not restore skipped, SIGTERM and SIGINT
stopping at a checkpoint, and a full disk.

One uninterrupted run (`run_a`, in this process) is the reference, and the one learning run of
the suite. The fault tests resume copies cut back to a late checkpoint, in subprocesses (those
that are killed or signalled) or in this process (whose programs are compiled already), and
finish them here. The subprocesses share a persistent compilation cache of this module's own.
The reference run writes its programs there (it only writes: the cache is new, and it is off
again in this process once the run ends, since reading cached CPU executables in-process has
segfaulted, conftest.py), and the subprocesses read them: a fresh run traces the carry's shapes
as a resume does, so that both lower the training epoch to the same text (train/run.py).
"""
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from conftest import CACHE, cache_env
from jax.experimental.compilation_cache import compilation_cache as jax_cache

from morpholander_jax import cli
from morpholander_jax.config import override
from morpholander_jax.policy_numpy import NumpyPolicy
from morpholander_jax.train import loop as train_loop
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


CHILD_ENV: dict = {}  # the subprocesses' environment, with this module's compilation cache


@pytest.fixture(scope="module", autouse=True)
def _child_cache(tmp_path_factory):
    cache = {} if CACHE else {"JAX_COMPILATION_CACHE_DIR": str(tmp_path_factory.mktemp("jax_cache")),
                              "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0.5",
                              "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}
    CHILD_ENV.update(cache_env(**cache))
    yield
    CHILD_ENV.clear()


def _cli(*args, command="train"):
    extra = ["--no-progress"] if command == "train" else []
    return subprocess.Popen([sys.executable, "-m", "morpholander_jax", command, *extra, *args],
                            env=CHILD_ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _files(run):
    """path -> (size, mtime) of everything in a run folder."""
    return {str(p.relative_to(run)): (p.stat().st_size, p.stat().st_mtime_ns) for p in run.rglob("*") if p.is_file()}


def _state(run, step):
    ck = Checkpoints(run / "checkpoints", read_only=True)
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

    original = train_loop.run_interval

    def timed(*args, **kwargs):
        result = original(*args, **kwargs)
        intervals.append(time.perf_counter())
        return result

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    train_loop.run_interval = timed
    fill = "JAX_COMPILATION_CACHE_DIR" in CHILD_ENV and not CACHE  # the module's own cache, still empty
    if fill:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        jax_cache.set_cache_dir(CHILD_ENV["JAX_COMPILATION_CACHE_DIR"])
        jax_cache.reset_cache()  # a cache this process looked up before is looked up again
    try:
        summary = train_run.train(CFG, out, show_progress=False)
    finally:
        train_loop.run_interval = original
        jax.monitoring.unregister_event_duration_listener(on_duration)
        if fill:
            jax_cache.set_cache_dir(None)
            jax_cache.reset_cache()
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
    # the followers close on the hover point (approach) and end nearer to it
    a0, a1 = rows[0]["eval/episode_reward/approach"], rows[-1]["eval/episode_reward/approach"]
    assert a1 > a0 + 0.2 * abs(a0), (a0, a1)
    e0, e1 = rows[0]["eval/episode_landing_error_cm"], rows[-1]["eval/episode_landing_error_cm"]
    assert e1 < 0.8 * e0, (e0, e1)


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
    for step in ck.steps():  # ppo.policy_ema 0: the evaluated, exported policy is the trained one
        state = ck.restore(step)
        average, trained = jax.tree.leaves(state["policy_average"]), jax.tree.leaves(state["params"]["policy"])
        assert len(average) == len(trained) > 0 and all(np.array_equal(a, b) for a, b in zip(average, trained))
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
    """A copy of the run cut back to its checkpoint at STEPS[-4] (with the row of STEPS[-3]
    logged but not checkpointed, as a kill between the two leaves it) resumes in a subprocess,
    which is SIGKILLed once it saved STEPS[-2]; this process finishes it. Each checkpoint equals
    the uninterrupted run's bit for bit, every evaluation has one row, and wall_s adds up."""
    out_a, summary_a, _, _ = run_a
    out = _cut_back(out_a, tmp_path / "b", len(STEPS) - 4)
    rows_a = read_metrics(out_a / "metrics.jsonl")
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows_a[:len(STEPS) - 2]))

    proc = _cli("--resume", str(out))
    deadline = time.time() + 2400
    while time.time() < deadline and proc.poll() is None and not (out / "checkpoints" / str(STEPS[-2])).exists():
        time.sleep(0.1)
    assert proc.poll() is None, proc.stdout.read()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    log = proc.stdout.read()
    assert "compiling the training epoch" in log  # the phases are told apart
    if not CACHE:  # the module's own cache: the resume read the epoch that the reference run compiled
        epochs = sorted(p.name for p in pathlib.Path(CHILD_ENV["JAX_COMPILATION_CACHE_DIR"]).glob("jit__epoch_one-*"))
        assert len(epochs) == 1, epochs
    assert not (out / "final.json").exists()
    for s in STEPS[:-1]:  # the other process computed what this one did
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
    assert summary["wall_s"] >= ck.meta(STEPS[-2])["wall_s"] > ck.meta(STEPS[-4])["wall_s"]
    ck.close()
    assert all(a["wall_s"] < b["wall_s"] for a, b in zip(rows, rows[1:]))
    assert summary["final_metrics"]["eval/episode_reward"] == summary_a["final_metrics"]["eval/episode_reward"]


# --- the run folder under faults ------------------------------------------------------------
WALL_CLOCK = ("wall_s", "training/sps", "training/walltime", "eval/epoch_eval_time", "eval/sps")


def _cut_back(out_a, out, last: int):
    """A copy of the reference as a process killed after its checkpoint at STEPS[last] leaves
    it: no later checkpoint, no final.json, the rows up to that step."""
    shutil.copytree(out_a, out)
    for s in STEPS[last + 1:]:
        shutil.rmtree(out / "checkpoints" / str(s))
    (out / "final.json").unlink()
    rows = read_metrics(out_a / "metrics.jsonl")[:last + 1]
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return out


def _cut(folder):
    """Every file of a checkpoint cut to half its length."""
    for p in folder.rglob("*"):
        if p.is_file():
            os.truncate(p, p.stat().st_size // 2)


def _steps(run):
    ck = Checkpoints(run / "checkpoints", read_only=True)
    try:
        return ck.steps()
    finally:
        ck.close()


def _ends_as_the_reference(out, out_a):
    """The same checkpoints kept, each equal to the reference's bit for bit, and the same rows,
    wall-clock fields aside; final.json written and no temporary folder left."""
    assert _steps(out) == STEPS
    for s in STEPS:
        assert _same(_state(out, s), _state(out_a, s)), s
    rows, rows_a = read_metrics(out / "metrics.jsonl"), read_metrics(out_a / "metrics.jsonl")
    assert [r["step"] for r in rows] == STEPS
    for r, ra in zip(rows, rows_a):
        assert {k: v for k, v in r.items() if k not in WALL_CLOCK} == {k: v for k, v in ra.items() if k not in WALL_CLOCK}
    assert json.loads((out / "final.json").read_text())["env_steps"] == STEPS[-1]
    assert not [p for p in (out / "checkpoints").iterdir() if ".orbax-checkpoint-tmp" in p.name]


def _wait_for(proc, text: str, timeout: float = 900) -> str:
    """The child's output up to the line holding `text` (AssertionError if it ends first)."""
    seen, deadline = [], time.time() + timeout
    while time.time() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return "".join(seen)
    raise AssertionError(f"no {text!r} in: {''.join(seen)}")


def _noise(text: str) -> list[str]:
    return [line for line in text.splitlines() if any(w in line for w in ("Traceback", "Error", "ERROR", "Event loop"))
            and "error:" not in line and "does not restore" not in line]


@pytest.mark.timeout(900)
def test_resume_and_export_skip_checkpoints_that_do_not_restore(run_a, tmp_path, capfd):
    """The newest checkpoint cut to half its length (every file, as a copy that was interrupted
    leaves it) and the one before of another config (a policy layer 32 wide, not 64): export
    and resume name each in one line, skip it and take the newest that restores; the resumed run
    ends as the reference did, and the skipped ones stay on disk (moved aside as the run writes
    their steps again)."""
    out_a = run_a[0]
    out = _cut_back(out_a, tmp_path / "b", len(STEPS) - 1)
    ckdir = out / "checkpoints"
    _cut(ckdir / str(STEPS[-1]))
    ck = Checkpoints(ckdir, read_only=True)
    state, meta = ck.restore(STEPS[-2]), ck.meta(STEPS[-2])
    ck.close()
    for policy in (state["params"]["policy"], state["policy_average"]):
        layer = policy["params"]["hidden_0"]
        layer["kernel"], layer["bias"] = layer["kernel"][:, :32], layer["bias"][:32]
    shutil.rmtree(ckdir / str(STEPS[-2]))
    ck = Checkpoints(ckdir, keep=len(STEPS))
    ck.save(STEPS[-2], state, {k: v for k, v in meta.items() if k not in ("format", "env_steps", "env_saved")})
    ck.close()
    skipped = [f"{ckdir.resolve() / str(STEPS[-1])} does not restore: meta: JSONDecodeError",
               f"{ckdir.resolve() / str(STEPS[-2])} is not this run's: policy_average/params/hidden_0/kernel is [9, 32], "
               "the run's config makes [9, 64]"]

    done = _cli("--run", str(out), "--out", str(tmp_path / "p.npz"), "--no-onnx", "--checkpoint", "latest",
                command="export")  # a process of its own: nothing left to report at its exit either
    log, _ = done.communicate(timeout=300)
    assert done.returncode == 0, log
    assert f"(checkpoint {STEPS[-3]}: latest)" in log and not _noise(log), log
    said = [line for line in log.splitlines() if "skipped (left as it is)" in line]
    assert len(said) == 2 and all(w in line for w, line in zip(skipped, said)), said
    capfd.readouterr()
    rows = read_metrics(out_a / "metrics.jsonl")[:-2]
    best = max((rank({"stage": 0, "eval": {"landed_fraction": r["eval/episode_landed_fraction"],
                                           "landing_score_cm": r["eval/landing_score_cm"]}}), r["step"]) for r in rows)[1]
    assert cli.main(["export", "--run", str(out), "--out", str(tmp_path / "q.npz"), "--no-onnx"]) == 0
    assert f"(checkpoint {best}: best of {len(STEPS)} by evaluation" in capfd.readouterr().out
    assert cli.main(["export", "--run", str(out), "--out", str(tmp_path / "r.npz"), "--checkpoint", str(STEPS[-1])]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("morpholander_jax export: error: checkpoint") and skipped[0] in err[0]

    assert cli.main(["train", "--resume", str(out), "--no-progress"]) == 0
    err = capfd.readouterr().err
    said = [line for line in err.splitlines() if "skipped (left as it is)" in line]
    skipped[1] = (f"{ckdir.resolve() / str(STEPS[-2])} is not this run's: state/params/policy/params/hidden_0/bias "
                  "is float32[32], this run's is float32[64]")  # resume compares the whole learner
    assert len(said) == 2 and all(w in line for w, line in zip(skipped, said)), err
    assert f"resuming at {STEPS[-3]} env steps" in err and not _noise(err), err
    _ends_as_the_reference(out, out_a)
    assert (ckdir / f"{STEPS[-1]}.unreadable").is_dir() and (ckdir / f"{STEPS[-2]}.unreadable").is_dir()


def test_resume_and_export_of_checkpoints_none_of_which_restores(run_a, tmp_path, capfd):
    """One line, exit status 2, and nothing in the run folder changed."""
    out = _cut_back(run_a[0], tmp_path / "b", 1)
    for s in STEPS[:2]:
        _cut(out / "checkpoints" / str(s))
    before = _files(out)
    capfd.readouterr()
    assert cli.main(["train", "--resume", str(out), "--no-progress"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("morpholander_jax train: error: ") and \
        "none of its 2 checkpoints restores" in err[0] and err[0].endswith("nothing was changed"), err
    assert cli.main(["export", "--run", str(out), "--out", str(tmp_path / "p.npz")]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none of its 2 checkpoints restores" in err[0], err
    assert _files(out) == before


@pytest.mark.timeout(1800)
def test_kills_inside_a_checkpoint_write_and_an_epoch_then_resume_ends_the_same(run_a, tmp_path):
    """The short soak (scripts/soak_resume.py kills 20 times): a copy resumed from STEPS[-3] is
    SIGKILLed while orbax writes STEPS[-2] (its temporary folder there), resumed and SIGKILLed
    inside its first training epoch, then finished here: it ends as the run never killed."""
    out_a = run_a[0]
    out = _cut_back(out_a, tmp_path / "b", len(STEPS) - 3)
    ckdir = out / "checkpoints"
    tmp = ckdir / f"{STEPS[-2]}.orbax-checkpoint-tmp"
    proc = _cli("--resume", str(out))
    while proc.poll() is None and not tmp.exists():
        time.sleep(0.001)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    log = proc.stdout.read()
    assert f"resuming at {STEPS[-3]} env steps" in log, log
    assert tmp.is_dir() and _steps(out) == STEPS[:-2]  # killed inside the write: nothing listed
    assert read_metrics(out / "metrics.jsonl")[-1]["step"] == STEPS[-2]  # its row, logged before

    proc = _cli("--resume", str(out))
    log = _wait_for(proc, "compiling the evaluation rollout")  # the first epoch starts now
    time.sleep(1.0)  # an epoch: one training step of 1280 env steps, several seconds
    assert proc.poll() is None, log + proc.stdout.read()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not tmp.exists()  # the resumed process removed the unfinished write
    assert _steps(out) == STEPS[:-2] and read_metrics(out / "metrics.jsonl")[-1]["step"] == STEPS[-3]

    train_run.train(CFG, out, resume=True, show_progress=False)
    _ends_as_the_reference(out, out_a)


@pytest.mark.timeout(1200)
def test_sigterm_stops_after_the_epoch_at_a_checkpoint_and_resume_loses_nothing(run_a, tmp_path):
    """SIGTERM inside the first epoch of a resumed copy: that epoch (one training step here)
    ends, a checkpoint is written there (no evaluation, no row), one line, exit status 143; the
    resume goes on from it and ends as the reference did (the checkpoint between evaluations
    deleted once the interval's own is written)."""
    out_a = run_a[0]
    out = _cut_back(out_a, tmp_path / "b", len(STEPS) - 2)
    proc = _cli("--resume", str(out))
    _wait_for(proc, "compiling the evaluation rollout")
    time.sleep(1.0)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=300)
    delay = time.perf_counter() - t0
    log = proc.stdout.read()
    at = STEPS[-2] + CFG.ppo.env_steps_per_training_step
    assert proc.returncode == 143, log
    assert log.strip().splitlines()[-1] == (f"morpholander_jax train: stopped by SIGTERM at {at} env steps (checkpoint "
                                            f"{(out / 'checkpoints').resolve() / str(at)}); `train --resume {out}` continues")
    print(f"SIGTERM to exit: {delay:.1f} s")
    ck = Checkpoints(out / "checkpoints", read_only=True)
    meta = ck.meta(at)
    ck.close()
    assert meta["epochs"] == 1 and "eval" not in meta and rank(meta) is None
    assert read_metrics(out / "metrics.jsonl")[-1]["step"] == STEPS[-2]

    train_run.train(CFG, out, resume=True, show_progress=False)
    _ends_as_the_reference(out, out_a)


@pytest.mark.slow  # 45 s; SIGTERM's test takes the same path through the driver
@pytest.mark.timeout(1200)
def test_sigint_during_a_compile_stops_at_the_checkpoint_it_resumed(run_a, tmp_path):
    """Ctrl-C while the resumed copy compiles: it stops once that compile ends, at the
    checkpoint it started from (nothing to save), one line, exit status 130."""
    out = _cut_back(run_a[0], tmp_path / "b", len(STEPS) - 2)
    proc = _cli("--resume", str(out))
    _wait_for(proc, "compiling the training epoch")  # the evaluation's compile starts now
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=600)
    log = proc.stdout.read()
    assert proc.returncode == 130, log
    assert log.strip().splitlines()[-1].startswith(f"morpholander_jax train: stopped by SIGINT at {STEPS[-2]} env steps")
    assert _steps(out) == STEPS[:-1] and not _noise(log)


@pytest.fixture
def small_disk(tmp_path):
    """A 32 MiB tmpfs, unmounted after the test (mounting needs root: skipped elsewhere)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a full disk is a tmpfs here, and mount -t tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=32m", "tmpfs", str(disk)], capture_output=True, text=True)
    if done.returncode:
        pytest.skip(f"mount -t tmpfs failed: {done.stderr.strip()}")
    yield disk
    if subprocess.run(["umount", str(disk)], capture_output=True).returncode:
        subprocess.run(["umount", "-l", str(disk)], check=False)  # busy: detach it now, free it when closed


def _fill(disk, leave: int = 0) -> None:
    """A ballast file leaving about `leave` bytes free on `disk` (unbuffered: nothing left to
    fail at close)."""
    fd = os.open(disk / "ballast", os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    try:
        while (free := os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize) > leave:
            os.write(fd, b"\0" * min(free - leave, 1 << 20))
    except OSError:
        pass
    finally:
        os.close(fd)


def _readable_until(out, out_a, last: int):
    """Every checkpoint up to STEPS[last] restores and equals the reference's."""
    assert _steps(out) == STEPS[:last + 1]
    for s in STEPS[:last + 1]:
        assert _same(_state(out, s), _state(out_a, s)), s


@pytest.mark.timeout(900)
def test_full_disk_while_writing_a_checkpoint(run_a, small_disk, capfd):
    """A tmpfs with room for the row but not the checkpoint: one line naming the checkpoint,
    exit status 1, every earlier checkpoint restores; with room again, resume ends as the
    reference did."""
    out_a = run_a[0]
    out = _cut_back(out_a, small_disk / "b", len(STEPS) - 2)
    leave = 256 << 10
    assert sum(p.stat().st_size for p in (out / "checkpoints" / str(STEPS[-2])).rglob("*") if p.is_file()) > 4 * leave
    _fill(small_disk, leave)
    capfd.readouterr()
    assert cli.main(["train", "--resume", str(out), "--no-progress"]) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert err[-1] == f"morpholander_jax train: error: {(out / 'checkpoints').resolve() / str(STEPS[-1])}: " \
                      "No space left on device" and not _noise("\n".join(err[:-1])), err
    _readable_until(out, out_a, len(STEPS) - 2)
    (small_disk / "ballast").unlink()
    train_run.train(CFG, out, resume=True, show_progress=False)
    _ends_as_the_reference(out, out_a)


@pytest.mark.timeout(900)
def test_full_disk_while_writing_an_evaluation(run_a, small_disk, capfd, monkeypatch):
    """The disk fills during the last interval's training: the evaluation's row (metrics.jsonl,
    or its TensorBoard events where the row fitted in the file's last page) cannot be written;
    one line naming the file, exit status 1, every earlier checkpoint restores."""
    out_a = run_a[0]
    out = _cut_back(out_a, small_disk / "b", len(STEPS) - 2)
    original = train_loop.run_interval

    def filling(*args, **kwargs):
        result = original(*args, **kwargs)
        _fill(small_disk)
        return result
    monkeypatch.setattr(train_loop, "run_interval", filling)
    capfd.readouterr()
    assert cli.main(["train", "--resume", str(out), "--no-progress"]) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert err[-1] in [f"morpholander_jax train: error: {out / name}: No space left on device"
                       for name in ("metrics.jsonl", "tensorboard")] and not _noise("\n".join(err[:-1])), err
    _readable_until(out, out_a, len(STEPS) - 2)
    assert [r["step"] for r in read_metrics(out / "metrics.jsonl")][:len(STEPS) - 1] == STEPS[:-1]
