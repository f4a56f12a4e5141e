"""`train`: a run folder trained through its curriculum plan by the one trainer (train/ppo.py).

Its programs compile once (shown as phases), for every curriculum stage; per evaluation interval the bar moves per
epoch, then come the evaluation, its metrics.jsonl row and a checkpoint (in that order, so every
evaluated checkpoint's step has its row). The initial evaluation and checkpoint are at step 0.

Resume: the newest checkpoint that restores (the learner with this run's shapes, the key, the
worlds, and a position on this run's plan; each one skipped is named on stderr and left on
disk); rows after its step (logged by a process killed before its next checkpoint) are dropped,
so a resumed run writes what the uninterrupted one writes, and wall_s goes on from the
checkpoint's. Checkpoints of which none restores: NotResumable, before anything is changed. A
finished run (final.json with the plan's last step checkpointed) is left as it is.

Stop (SIGINT, SIGTERM: train/stop.py): between two epochs the run checkpoints where it is, then
raises Stopped. Such a checkpoint has no evaluation and no row; it holds the interval's running
metric sums, from which a resume goes on to the interval's row of the uninterrupted run, and it
is deleted once that interval's evaluated checkpoint is written. A stop that comes in an
interval's last epoch, its evaluation or its checkpoint takes effect after that checkpoint.

Run folder: config.json (resolved), metrics.jsonl, tensorboard/, checkpoints/<env steps>/,
learning_curve.png, and final.json once finished (written last, atomically).
"""
from __future__ import annotations

import functools
import json
import pathlib
import sys
import time

import jax
import numpy as np

from morpholander_jax.config import to_json
from morpholander_jax.files import atomic_write, remove_leftovers
from morpholander_jax.envs.config import STAGES
from morpholander_jax.train import eval_summary
from morpholander_jax.train.curriculum import stage_at
from morpholander_jax.train.checkpoint import FORMAT, Checkpoints, Unreadable
from morpholander_jax.train.orbax_reports import one_line
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.devices import (check_devices, init_distributed, laid_out, process_folder, replicated,
                                            worlds_sharded)
from morpholander_jax.train.interval import member
from morpholander_jax.train.logger import RunLogger, keep_rows_until, read_metrics
from morpholander_jax.train.loop import Position, drive
from morpholander_jax.train.plan import Stage, eval_steps, plan, total_env_steps
from morpholander_jax.train.plots import learning_curve
from morpholander_jax.train.ppo import Carry, Trainer, env_steps, hyper_of, structure
from morpholander_jax.train.progress import Progress
from morpholander_jax.train.stop import StopRequests, Stopped


class NotResumable(ValueError):
    """A run folder with checkpoints of which none restores; nothing was changed."""


@functools.lru_cache(maxsize=4)
def trainer_for(structure_cfg: TrainConfig) -> Trainer:
    """One trainer per program structure and process: its compiled programs serve every later
    run of that structure (a sweep's groups, a resume in the same process)."""
    return Trainer(structure_cfg)


def finished_summary(out: pathlib.Path, total: int) -> dict | None:
    """final.json of a run whose plan's last step is checkpointed, else None."""
    final, ckdir = out / "final.json", out / "checkpoints"
    if not (final.is_file() and ckdir.is_dir()):
        return None
    try:
        summary = json.loads(final.read_text())
    except json.JSONDecodeError:  # not written by this version, which writes it atomically
        return None
    ckpts = Checkpoints(ckdir, read_only=True)
    try:
        return summary if total in ckpts.steps() else None
    finally:
        ckpts.close()


def position(cfg: TrainConfig, stages: list[Stage], evals: list[tuple[int, int]], done: int, epochs: int
             ) -> tuple[int, int]:
    """(stage, env steps) of the carry after `done` intervals and `epochs` epochs of the next
    (ValueError if that is not on the plan)."""
    if epochs == 0 and 0 <= done <= len(evals):
        return evals[done - 1] if done else (0, 0)
    if 0 <= done < len(evals) and 0 < epochs < stages[evals[done][0]].epochs_per_eval:
        stage = evals[done][0]
        start = evals[done - 1][1] if done else 0
        return stage, start + epochs * stages[stage].steps_per_epoch * cfg.ppo.env_steps_per_training_step
    raise ValueError(f"{done} intervals and {epochs} epochs is not a position of this run's plan "
                     f"({len(evals)} intervals)")


def _host(tree):
    """Member 0 of a [K, ...] device tree, as numpy (a replicated leaf from this process's copy)."""
    def one(x):
        x = x if x.is_fully_addressable else x.addressable_data(0)
        return np.asarray(jax.device_get(x))[0]
    return jax.tree.map(one, tree)


def _device(tree, sharding):
    """A member's host tree as a K = 1 device tree laid out by `sharding` (`laid_out`)."""
    return laid_out(jax.tree.map(lambda x: np.asarray(x)[None], tree), sharding)


def _member_shapes(tree):
    return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), tree)


class _Run:
    """The driver's state between epochs: position, wall clock, files."""

    def __init__(self, cfg: TrainConfig, out: pathlib.Path, show: bool):
        self.cfg, self.out = cfg, out
        self.stages = plan(cfg)
        self.evals = eval_steps(cfg, self.stages)  # (stage, step) after each interval
        self.trainer = trainer_for(structure(cfg))
        self.hyper = self.trainer.put_hyper(hyper_of([cfg]))
        self.ckpts: Checkpoints | None = None  # opened to write once `restore` found where to start
        self.logger: RunLogger | None = None  # opened once `restore` has cut metrics.jsonl back
        # position: intervals done, epochs done of the next one and their running metric sums
        self.done, self.epochs, self.sums = 0, 0, None
        self.wall0, self.train_s, self.interval_s = 0.0, 0.0, 0.0  # seconds before this process
        self.t0 = time.time()
        self.last: dict = {}
        self.show = show

    def wall(self) -> float:
        return self.wall0 + time.time() - self.t0

    def stage(self) -> int:
        return position(self.cfg, self.stages, self.evals, self.done, self.epochs)[0]

    def step(self) -> int:
        return position(self.cfg, self.stages, self.evals, self.done, self.epochs)[1]

    def open(self, unreadable: dict | None = None) -> None:
        """The checkpoints to write, knowing which ones the resume skipped; the leftovers of
        writes that a killed process never finished removed."""
        self.ckpts = Checkpoints(self.out / "checkpoints", self.cfg.keep_checkpoints, clean=True)
        self.ckpts.unreadable.update(unreadable or {})
        for name in ("config.json", "metrics.jsonl", "final.json"):
            remove_leftovers(self.out / name)

    def fresh(self) -> Carry:
        ts = self.trainer.init(self.hyper)
        return self.trainer.start(0, ts, self.hyper)

    def _load(self, ckpts: Checkpoints, step: int):
        """(meta, learner, key, worlds or None) saved at `step`, checked against this run
        (Unreadable if it does not restore as this run's)."""
        meta = ckpts.meta(step)
        where = f"checkpoint {ckpts.path(step)}"
        if meta["format"] != FORMAT:
            raise Unreadable(f"{where} has format {meta['format']}: it exports, but resumes only "
                             "with the version that wrote it")
        try:
            at = position(self.cfg, self.stages, self.evals, meta["evals_done"], meta.get("epochs", 0))
            if at[1] != step or meta["env_steps"] != step or meta["stage"] != stage_at(self.cfg, step):
                raise ValueError(f"its position is env step {at[1]} (curriculum stage "
                                 f"{STAGES[stage_at(self.cfg, at[1])]}) of this run's plan")
            env_saved = meta["env_saved"]
        except (KeyError, TypeError, ValueError) as exc:
            raise Unreadable(f"{where} is not this run's: {exc if isinstance(exc, ValueError) else one_line(exc)}"
                             ) from None
        shapes = self.trainer.carry_shapes(at[0], self.hyper)
        ts = ckpts.restore(step, _member_shapes(shapes.train))
        if env_steps(ts) != step:
            raise Unreadable(f"{where} is not this run's: its learner is at {env_steps(ts)} env steps")
        key, env = ckpts.restore_run(step, _member_shapes(shapes.key), _member_shapes(shapes.env), env_saved)
        return dict(meta, segment=at[0]), ts, key, env

    def restore(self) -> Carry | None:
        """The carry of the newest checkpoint that restores (its position, wall clock and rows
        kept), None without a checkpoint; NotResumable, with nothing changed, if none restores."""
        ckdir, found, unreadable = self.out / "checkpoints", None, {}
        if ckdir.is_dir():
            look = Checkpoints(ckdir, read_only=True)
            try:
                if look.steps():
                    step, _, found = look.pick("latest", functools.partial(self._load, look))
                unreadable = look.unreadable
            except ValueError as exc:  # no checkpoint restores
                raise NotResumable(f"{exc}; nothing was changed") from None
            finally:
                look.close()
        self.open(unreadable)
        if found is None:
            keep_rows_until(self.out / "metrics.jsonl", -1)
            return None
        self.ckpts.prune()  # the deletions of a process killed while pruning
        meta, ts, key, env = found
        self.done, self.epochs = meta["evals_done"], meta.get("epochs", 0)
        self.sums = {k: np.asarray(v, np.float64) for k, v in meta["sums"].items()} if self.epochs else None
        self.wall0, self.train_s, self.interval_s = meta["wall_s"], meta["train_s"], meta.get("interval_s", 0.0)
        rows = keep_rows_until(self.out / "metrics.jsonl", step)
        self.last = rows[-1] if rows and rows[-1]["step"] == step else {}
        m = self.trainer.mesh
        ts = _device(ts, replicated(m))
        if env is None:  # a multi-process run keeps no worlds: fresh ones
            return self.trainer.start(meta["segment"], ts, self.hyper)
        return Carry(train=ts, env=_device(env, worlds_sharded(m)), key=_device(key, replicated(m)))

    def evaluate(self, stage: int, carry: Carry, progress: Progress, training: dict, save: bool = True) -> None:
        """Evaluate, log the row, then checkpoint the carry at the current position."""
        with progress.phase(f"evaluating {self.cfg.ppo.num_eval_envs} worlds at {self.step()} env steps"):
            t0 = time.perf_counter()
            per_world = jax.device_get(self.trainer.evaluate(stage, carry.train, self.hyper))
            per_world = {k: np.asarray(v)[0] for k, v in per_world.items()}
            metrics = eval_summary.summarize(per_world, time.perf_counter() - t0, self.cfg.env)
        self.last = self.logger.log(self.step(), self.wall(), {**training, **metrics},
                                    stage=STAGES[stage_at(self.cfg, self.step())])
        progress.show_row(self.last)
        if save:
            self.checkpoint(stage, carry, {"eval": eval_summary.for_checkpoint(metrics)})

    def checkpoint(self, stage: int, carry: Carry, extra: dict | None = None) -> None:
        """Checkpoint the carry at the current position: after an evaluation with its summary
        (`extra`), between two with the interval's running sums."""
        state = _host(carry.train)
        assert env_steps(state) == self.step(), (env_steps(state), self.step())
        at = stage_at(self.cfg, self.step())  # the curriculum's: `best` prefers the later
        meta = {"stage": at, "stage_name": STAGES[at], "evals_done": self.done,
                "wall_s": self.wall(), "train_s": self.train_s, **(extra or {})}
        if self.epochs:
            meta.update(epochs=self.epochs, interval_s=self.interval_s,
                        sums={k: np.asarray(v, np.float64).tolist() for k, v in self.sums.items()})
        env = _host(carry.env) if jax.process_count() == 1 else None
        self.ckpts.save(self.step(), state, meta, key=_host(carry.key), env=env)

    def stopped(self, signum: int) -> Stopped:
        """The Stopped to raise at the current position (checkpointed, or before the first)."""
        saved = self.ckpts is not None and self.step() in self.ckpts.steps()
        return Stopped(signum, self.step(), self.ckpts.path(self.step()) if saved else None, self.out)

    def close(self, quiet: bool = False) -> None:
        """quiet: while an error propagates (a full disk may fail the closing flushes too)."""
        for closer in (self.logger, self.ckpts):
            try:
                if closer is not None:
                    closer.close()
            except Exception:
                if not quiet:
                    raise


def _train(run: _Run, resume: bool, progress: Progress, stop: StopRequests) -> None:
    """Train from the run folder's checkpoint (or anew) to the end of the plan."""
    cfg = run.cfg
    carry = run.restore() if resume else None
    if not resume:
        run.open()
        keep_rows_until(run.out / "metrics.jsonl", -1)
    restored = carry is not None
    if restored:
        print(f"{run.out}: resuming at {run.step()} env steps (checkpoint {run.ckpts.path(run.step())})",
              file=sys.stderr, flush=True)
    run.logger = RunLogger(run.out)
    progress.bar.update(run.step())
    if carry is None:
        carry = run.fresh()
        # jax numbers the epoch's nested functions by what the process traced before; tracing
        # the carry's shapes as `restore` does makes a resume lower the epoch to the same text,
        # so a persistent compilation cache that this run fills serves its resumes.
        run.trainer.carry_shapes(run.stage(), run.hyper)
    stage = run.stage()
    run.trainer.prepare(stage, carry, run.hyper)
    if not run.epochs and run.last.get("step") != run.step():  # the initial evaluation, or one lost with its process
        if stop():
            raise run.stopped(stop.signum)
        run.evaluate(stage, carry, progress, {}, save=not restored)

    def interval_done(stage: int, index: int, carry: Carry, metrics: dict, seconds: float) -> None:
        run.train_s += seconds
        run.interval_s += seconds
        training = member(metrics, 0)
        training.update({"training/sps": run.stages[stage].steps_per_eval * cfg.ppo.env_steps_per_training_step
                         / run.interval_s, "training/walltime": run.train_s})
        run.done, run.epochs, run.sums, run.interval_s = index + 1, 0, None, 0.0
        run.evaluate(stage, carry, progress, training)

    per_epoch = lambda stage: progress.advance(  # noqa: E731
        run.stages[stage].steps_per_epoch * cfg.ppo.env_steps_per_training_step)
    carry, stage, at, seconds = drive(run.trainer, run.hyper, carry, stage, run.evals,
                                      Position(run.done, run.epochs, run.sums), interval_done, per_epoch, stop)
    if at.done < len(run.evals):  # stopped: checkpointed where it is if it went on since the last one
        run.train_s += seconds
        run.interval_s += seconds
        if at.epochs > run.epochs:
            run.epochs, run.sums = at.epochs, at.sums
            run.checkpoint(stage, carry)
        raise run.stopped(stop.signum)


def check_run(cfg: TrainConfig, out: pathlib.Path, resume: bool) -> tuple[pathlib.Path, dict | None]:
    """What stops a run before any work, as ValueError naming it (the multi-host set-up, the
    devices for the config's batch sizes) -> (this process's run folder, the final summary where
    `resume` finds the run finished, else None). The first jax call of a run."""
    init_distributed(cfg)
    out = process_folder(pathlib.Path(out))
    check_devices(cfg)
    return out, finished_summary(out, total_env_steps(cfg, plan(cfg))) if resume else None


def train(cfg: TrainConfig, out: pathlib.Path, resume: bool = False, show_progress: bool = True) -> dict:
    """Train (or continue) the run in `out`; returns the final summary (also final.json).
    ValueError: `check_run`'s; NotResumable: `resume` of checkpoints none of which restores;
    Stopped: SIGINT or SIGTERM; OSError naming the file: a write failed (a full disk)."""
    out, summary = check_run(cfg, out, resume)
    if summary is not None:
        print(f"{out}: finished already at {summary['env_steps']} env steps (final.json); nothing changed",
              file=sys.stderr)
        return summary
    total = total_env_steps(cfg, plan(cfg))
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        with atomic_write(out / "config.json") as f:
            f.write(to_json(cfg).encode())
    run = _Run(cfg, out, show_progress)
    progress = Progress(total, 0, show_progress)
    run.trainer.phase = progress.phase
    failed = True
    with StopRequests() as stop:
        try:
            _train(run, resume, progress, stop)
            failed = False
        finally:
            progress.close()
            run.close(quiet=failed)
    summary = {"env_steps": run.step(), "wall_s": round(run.wall(), 1), "train_s": round(run.train_s, 1),
               "device": jax.devices()[0].device_kind, "devices": run.trainer.devices,
               "final_metrics": {k: v for k, v in run.last.items() if k.startswith("eval/") or k == "training/sps"}}
    if read_metrics(out / "metrics.jsonl"):
        learning_curve(out)
    with atomic_write(out / "final.json") as f:  # last: its presence says the run is complete
        f.write(json.dumps(summary, indent=2).encode())
    return summary
