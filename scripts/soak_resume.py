"""Kill -9 a small CPU training run at random moments, resume it after each kill, and compare
where it ends with a run of the same config that was never killed.

    python scripts/soak_resume.py [--kills 20] [--seed 0] [--out runs/soak] [--cache DIR]

1. `reference`: the config trained once, uninterrupted.
2. `warm`: a copy of it cut back one checkpoint and resumed, uninterrupted (its programs are a
   resumed run's, compiled once here; jax writes its persistent cache's entries in place, so no
   process is killed while it writes one).
3. `killed`: the config trained again, SIGKILLed `--kills` times one after another, each kill aimed
   at a random moment of a random kind (start-up, a training epoch, an evaluation, a
   metrics.jsonl row, a checkpoint write, final.json), then `train --resume` until it ends.
   The kill inside a checkpoint write lands while orbax's temporary folder exists (polled every
   millisecond); the ones inside a row or final.json land in a pause that the child's hooks put
   halfway through the write (its first half on disk). The hooks (this file's `--child` mode)
   wrap the project's own functions to log what the child is doing; they change no value.
Then the table: each kill, what it interrupted (from the child's log), what it left on disk and
where the next process started; and the comparison: the parameters of every checkpoint both runs
kept (bit for bit), the kept steps, and metrics.jsonl's rows without the wall-clock fields.
Writes <out>/soak.md and soak.json; exit status 1 if the killed run ends anywhere else.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import pathlib
import random
import shutil
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
# Stage 1, 8 worlds, 0.5 s episodes: 10 intervals of 2 one-step epochs (80 env steps each) and
# 11 evaluations on 4 worlds; keep 2 checkpoints and the best.
SETS = ["ppo.num_envs=8", "ppo.batch_size=8", "ppo.num_minibatches=2", "ppo.unroll_length=5",
        "ppo.num_updates_per_batch=1", "ppo.num_eval_envs=4", "ppo.num_evals=11", "ppo.num_timesteps=1600",
        "env.task.episode_s=0.5", "env.task.start_distance=0.6", "curriculum.hold_fraction=1", "seed=1",
        "keep_checkpoints=2"]
WALL_CLOCK = ("wall_s", "training/sps", "training/walltime", "eval/epoch_eval_time", "eval/sps")
KINDS = ("start-up", "epoch", "evaluation", "row", "checkpoint")
PAUSE_S = 3.0  # a hooked write's pause halfway, in which the kill lands
TMP = ".orbax-checkpoint-tmp"


# --- the child: the CLI with its steps logged ------------------------------------------------
def _child(trace: str, pause: str, argv: list[str]) -> int:
    """Run `morpholander_jax argv`, appending `time event ...` lines to `trace` (unbuffered, so a
    kill loses none); pause: 'row' or 'final' to stop PAUSE_S halfway through that write."""
    fd = os.open(trace, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def event(*words):
        os.write(fd, (" ".join([f"{time.time():.6f}", *map(str, words)]) + "\n").encode())

    event("start")
    from morpholander_jax import cli
    from morpholander_jax.train import checkpoint, logger, ppo, progress, run

    def traced(owner, name, kind, detail=lambda *a: ""):
        original = getattr(owner, name)

        def wrapper(*args, **kwargs):
            event("begin", kind, detail(*args))
            out = original(*args, **kwargs)
            event("end", kind)
            return out
        setattr(owner, name, wrapper)

    original_phase = progress.Progress.phase

    @contextlib.contextmanager
    def phase(self, what):
        kind = "evaluation" if what.startswith("evaluating") else "compile"
        event("begin", kind, what)
        with original_phase(self, what):
            yield
        event("end", kind)
    progress.Progress.phase = phase

    original_epoch, original_advance = ppo.Trainer.epoch, progress.Progress.advance

    def epoch(self, *args):
        event("begin", "epoch")
        return original_epoch(self, *args)

    def advance(self, steps):
        event("end", "epoch")
        return original_advance(self, steps)
    ppo.Trainer.epoch, progress.Progress.advance = epoch, advance

    original_restore, original_fresh = run._Run.restore, run._Run.fresh

    def restore(self):
        carry = original_restore(self)
        if carry is not None:
            event("resumed", self.step())
        return carry

    def fresh(self):
        event("anew", 0)
        return original_fresh(self)
    run._Run.restore, run._Run.fresh = restore, fresh

    traced(checkpoint.Checkpoints, "save", "checkpoint", lambda self, step, *a, **k: step)
    traced(checkpoint.Checkpoints, "prune", "prune")
    paused = {"final": pause != "final"}  # True: done (or not asked)

    class SlowOs:  # the logger's os: with pause 'row', every row's write pauses halfway
        def __getattr__(self, name):
            return getattr(os, name)

        def write(self, fd_, data):
            if pause != "row":
                return os.write(fd_, data)
            n = os.write(fd_, data[:len(data) // 2])
            event("torn", "row")
            time.sleep(PAUSE_S)
            return n
    logger.os = SlowOs()
    traced(logger.RunLogger, "log", "row", lambda self, step, *a, **k: step)

    original_atomic = run.atomic_write

    @contextlib.contextmanager
    def atomic_write(path):
        name = pathlib.Path(path).name
        with original_atomic(path) as f:
            if name != "final.json":
                yield f
                return
            event("begin", "final")

            class Half:
                def write(self, data):
                    if not paused["final"]:
                        paused["final"] = True
                        f.write(data[:len(data) // 2])
                        f.flush()
                        event("torn", "final")
                        time.sleep(PAUSE_S)
                        data = data[len(data) // 2:]
                    return f.write(data)
            yield Half()
        event("end", "final")
    run.atomic_write = atomic_write
    status = cli.main(argv)
    event("exit", status)
    return status


# --- the parent ------------------------------------------------------------------------------
def _events(trace: pathlib.Path) -> list[tuple[float, str, list[str]]]:
    if not trace.exists():
        return []
    out = []
    for line in trace.read_text().splitlines():
        t, kind, *rest = line.split()
        out.append((float(t), kind, rest))
    return out


def _start(args, out: pathlib.Path, trace: pathlib.Path, log: pathlib.Path, pause: str = "-",
           fresh_sets=None) -> subprocess.Popen:
    cmd = ["train", "--no-progress"]
    cmd += ["--resume", str(out)] if fresh_sets is None else ["--out", str(out), *[a for s in fresh_sets for a in ("--set", s)]]
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_COMPILATION_CACHE_DIR=str(args.cache),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.5", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
               XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=1".strip())
    return subprocess.Popen([sys.executable, __file__, "--child", str(trace), pause, "--", *cmd], cwd=ROOT, env=env,
                            stdout=log.open("w"), stderr=subprocess.STDOUT)


def _complete(args, out, name, fresh_sets=None) -> list:
    trace, log = args.out / f"{name}.trace", args.out / f"{name}.log"
    proc = _start(args, out, trace, log, fresh_sets=fresh_sets)
    if proc.wait() != 0:
        sys.exit(f"{name} run failed ({proc.returncode}): see {log}")
    return _events(trace)


def _open(events, t: float | None = None):
    """(kind, detail) of the step under way at time t (default: the end of `events`)."""
    stack = []
    for te, kind, rest in events:
        if t is not None and te > t:
            break
        if kind == "begin":
            stack.append((rest[0], " ".join(rest[1:])))
        elif kind == "end" and stack:
            stack.pop()
        elif kind == "torn" and stack:  # halfway through the write under way
            stack[-1] = (f"torn {rest[0]}", stack[-1][1])
    return stack[-1] if stack else None


def _durations(events, kind) -> list[float]:
    out, t0 = [], None
    for t, k, rest in events:
        if k == "begin" and rest[0] == kind:
            t0 = t
        elif k == "end" and rest[0] == kind and t0 is not None:
            out.append(t - t0)
            t0 = None
    return out


def _aim_and_kill(proc, trace, ckdir, kind, rng, typical, plan_intervals):
    """Wait for the moment of `kind` chosen at random, SIGKILL the child; (kill time, aim text)."""
    t_start = time.time()
    if kind == "start-up":  # imports, restore, compiles: until the first epoch or evaluation
        delay = rng.uniform(0, typical["start-up"])
        while time.time() < t_start + delay and proc.poll() is None and not any(
                k == "begin" and r[0] in ("epoch", "evaluation") for _, k, r in _events(trace)):
            time.sleep(0.005)
        aim = f"{delay:.1f} s after start (or its first epoch)"
    else:
        events, position = [], None
        while position is None and proc.poll() is None:  # where it resumed
            events = _events(trace)
            position = next((int(r[0]) for _, k, r in events if k in ("resumed", "anew")), None)
            time.sleep(0.005)
        if position is None:
            return None, f"{kind}: the process ended first"
        # which occurrence: later ones let the run progress, while enough of it is left
        left = plan_intervals - position // typical["interval_steps"] - 2
        nth = 1 if kind == "final" else 1 + rng.randrange(max(1, min(3, left)))
        target = {"row": "torn", "final": "torn"}.get(kind, "begin")
        since = None
        while proc.poll() is None:
            events = _events(trace)
            hits = [t for t, k, r in events if k == target and r and r[0] == kind]
            if len(hits) >= nth:
                since = hits[nth - 1]
                break
            if kind != "final" and any(k == "begin" and r[0] == "final" for _, k, r in events):
                since = time.time()  # the run reached its end first: kill in final.json's write
                break
            time.sleep(0.002)
        if since is None:
            return None, f"{kind}: the process ended first"
        if kind == "checkpoint":  # orbax's temporary folder: the write under way
            while proc.poll() is None and not (ckdir.is_dir() and any(TMP in p.name for p in ckdir.iterdir())):
                time.sleep(0.001)
            aim = f"checkpoint write #{nth} (its temporary folder seen)"
        elif kind in ("row", "final"):
            time.sleep(rng.uniform(0.1, 0.8) * PAUSE_S)
            aim = f"{'metrics.jsonl row' if kind == 'row' else 'final.json'} write, halfway"
        else:
            length = typical[kind]
            time.sleep(rng.uniform(0.05, 0.9) * length)
            aim = f"{kind} #{nth}, {time.time() - since:.2f} s in (typically {length:.2f} s)"
    t_kill = time.time()
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.wait()
    return t_kill, aim


def _left(run: pathlib.Path) -> str:
    """What a kill left: committed checkpoints, temporary folders, rows, final.json."""
    ckdir = run / "checkpoints"
    names = sorted(p.name for p in ckdir.iterdir()) if ckdir.is_dir() else []
    steps = sorted(int(n) for n in names if n.isdigit())
    tmp = [n.split(".")[0] for n in names if TMP in n]
    text = (run / "metrics.jsonl").read_bytes().decode() if (run / "metrics.jsonl").exists() else ""
    rows = text.count("\n")
    torn = " + a cut line" if text and not text.endswith("\n") else ""
    parts = [f"ckpts {','.join(map(str, steps)) or 'none'}"]
    if tmp:
        parts.append(f"tmp {','.join(tmp)}")
    parts.append(f"{rows} rows{torn}")
    if (run / "final.json").exists():
        parts.append("final.json")
    if any(p.name.startswith(".final.json.") for p in run.iterdir()):
        parts.append("final.json's temp file")
    return "; ".join(parts)


def _describe(events, t_kill, ckdir) -> str:
    """What was under way at the kill, from the child's log."""
    if not any(k in ("resumed", "anew") for t, k, _r in events if t <= t_kill):
        return "start-up (imports, finding the checkpoint)"
    top = _open(events, t_kill)
    if top is None:
        return "between steps (host)"
    kind, detail = top
    if kind == "compile":
        return detail
    if kind == "checkpoint":
        tmp = ckdir / f"{detail}{TMP}"
        return f"checkpoint {detail} write" + (" (its temporary folder left)" if tmp.exists() else " (committed)")
    if kind == "torn row":
        return "metrics.jsonl row write (half on disk)"
    if kind == "torn final":
        return "final.json write (half on disk)"
    return {"epoch": "training epoch", "row": "metrics.jsonl row", "prune": "pruning old checkpoints",
            "final": "final.json", "evaluation": detail}.get(kind, kind)


def _compare(reference: pathlib.Path, killed: pathlib.Path) -> tuple[bool, list[str]]:
    sys.path.insert(0, str(ROOT))
    import jax
    import numpy as np

    from morpholander_jax.train.checkpoint import Checkpoints
    from morpholander_jax.train.logger import read_metrics
    ca, cb = Checkpoints(reference / "checkpoints", read_only=True), Checkpoints(killed / "checkpoints", read_only=True)
    lines, ok = [], True
    try:
        sa, sb = ca.steps(), cb.steps()
        ok &= sa == sb
        lines.append(f"checkpoints kept: reference {sa}, killed run {sb}" + ("" if sa == sb else "  DIFFER"))
        n = 0
        for s in sorted(set(sa) & set(sb)):
            x, y = jax.tree.leaves(ca.restore(s)), jax.tree.leaves(cb.restore(s))
            same = len(x) == len(y) and all(np.array_equal(p, q) for p, q in zip(x, y))
            ok &= same
            n += len(x)
            if not same:
                lines.append(f"checkpoint {s}: parameters DIFFER")
        lines.append(f"parameters: {n} arrays of {len(set(sa) & set(sb))} checkpoints compared, "
                     + ("all bit-identical" if ok else "NOT all identical"))
    finally:
        ca.close()
        cb.close()
    ra, rb = read_metrics(reference / "metrics.jsonl"), read_metrics(killed / "metrics.jsonl")
    strip = [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in ra]
    same_rows = strip == [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rb]
    ok &= same_rows
    lines.append(f"metrics.jsonl: reference steps {[r['step'] for r in ra]}, killed run {[r['step'] for r in rb]}; "
                 + ("identical rows" if same_rows else "rows DIFFER") + f" (without {', '.join(WALL_CLOCK)})")
    leftovers = [p.name for p in (killed / "checkpoints").iterdir() if TMP in p.name]
    leftovers += [p.name for p in killed.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp")]
    ok &= not leftovers
    lines.append(f"temporary files or folders left: {leftovers or 'none'}")
    return ok, lines


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        sys.path.insert(0, str(ROOT))
        return _child(sys.argv[2], sys.argv[3], sys.argv[sys.argv.index("--") + 1:])
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kills", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/soak"))
    p.add_argument("--cache", type=pathlib.Path, default=None, help="jax's compilation cache (default <out>/jax_cache)")
    args = p.parse_args()
    args.out = args.out.resolve()
    args.cache = (args.cache or args.out / "jax_cache").resolve()
    shutil.rmtree(args.out / "reference", ignore_errors=True)
    shutil.rmtree(args.out / "warm", ignore_errors=True)
    shutil.rmtree(args.out / "killed", ignore_errors=True)
    for f in args.out.glob("*.trace"):
        f.unlink()
    args.out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(args.seed)
    t0 = time.time()

    print("reference run (uninterrupted) ...", flush=True)
    ref_events = _complete(args, args.out / "reference", "reference", fresh_sets=SETS)
    warm = args.out / "warm"
    shutil.copytree(args.out / "reference", warm)
    (warm / "final.json").unlink()
    shutil.rmtree(warm / "checkpoints" / str(max(int(p.name) for p in (warm / "checkpoints").iterdir())))
    print("resumed copy (uninterrupted) ...", flush=True)
    warm_events = _complete(args, warm, "warm")
    ready = max(t for t, k, r in warm_events if k == "end" and r[0] == "compile")
    cfg_plan = json.loads((args.out / "reference" / "config.json").read_text())["ppo"]
    intervals = cfg_plan["num_evals"] - 1
    typical = {"start-up": ready - warm_events[0][0] + 2.0,  # the interpreter's start before the first event
               "epoch": float(sorted(_durations(ref_events, "epoch"))[len(_durations(ref_events, "epoch")) // 2]),
               "evaluation": float(max(_durations(ref_events, "evaluation"))),
               "interval_steps": cfg_plan["num_timesteps"] // intervals}
    print(f"typical: {typical}", flush=True)

    kinds = [KINDS[i % len(KINDS)] for i in range(args.kills - 1)]
    rng.shuffle(kinds)
    kinds.append("final")
    killed = args.out / "killed"
    ckdir = killed / "checkpoints"
    rows, previous = [], None
    for i, kind in enumerate(kinds, 1):
        trace, log = args.out / f"killed_{i:02d}.trace", args.out / f"killed_{i:02d}.log"
        fresh = not (killed / "config.json").exists()
        t_launch = time.time()
        proc = _start(args, killed, trace, log, pause={"row": "row", "final": "final"}.get(kind, "-"),
                      fresh_sets=SETS if fresh else None)
        t_kill, aim = _aim_and_kill(proc, trace, ckdir, kind, rng, typical, intervals)
        events = _events(trace)
        start_at = next((f"{'resumed at' if k == 'resumed' else 'anew at'} {r[0]}" for _, k, r in events
                         if k in ("resumed", "anew")), "(killed in its start-up)")
        if previous is not None:
            previous["next"] = start_at
        row = {"kill": i, "aim": aim, "at_s": round(t_kill - t_launch, 2) if t_kill else None,
               "interrupted": _describe(events, t_kill, ckdir) if t_kill else "nothing (it ended)",
               "left": _left(killed), "next": ""}
        rows.append(row)
        previous = row
        print(f"kill {i:2d}: {row['aim']}: at {row['at_s']} s, {row['interrupted']}; left {row['left']}", flush=True)

    trace, log = args.out / "killed_final.trace", args.out / "killed_final.log"
    proc = _start(args, killed, trace, log)
    status = proc.wait()
    events = _events(trace)
    previous["next"] = next((f"resumed at {r[0]}" for _, k, r in events if k == "resumed"), "anew") + \
        f", finished (exit {status})"
    ok, summary = _compare(args.out / "reference", killed)
    ok &= status == 0

    table = ["| # | aimed at | killed at (s after start) | what it interrupted | left on disk | next `train --resume` |",
             "|---:|---|---:|---|---|---|"]
    table += [f"| {r['kill']} | {r['aim']} | {r['at_s']} | {r['interrupted']} | {r['left']} | {r['next']} |" for r in rows]
    text = "\n".join(table + [""] + [f"- {s}" for s in summary] +
                     [f"- {len(rows)} kills in {time.time() - t0:.0f} s; " + ("PASS" if ok else "FAIL")])
    print(text)
    (args.out / "soak.md").write_text(text + "\n")
    (args.out / "soak.json").write_text(json.dumps({"kills": rows, "summary": summary, "ok": ok}, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
