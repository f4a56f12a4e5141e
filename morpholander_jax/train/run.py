"""`train`: a run folder trained through its curriculum plan by the one trainer (train/ppo.py).

Per stage its programs compile once (shown as phases); per evaluation interval the bar moves per
epoch, then come the evaluation, its metrics.jsonl row and a checkpoint (in that order, so every
checkpoint's step has its row). The initial evaluation and checkpoint are at step 0.
Resume: the latest checkpoint's learner, worlds, key and plan position; rows after its step
(logged by a process killed before its next checkpoint) are dropped, so a resumed run writes what
the uninterrupted one writes, and wall_s goes on from the checkpoint's. A finished run (final.json
with the plan's last step checkpointed) is left as it is.

Run folder: config.json (resolved), metrics.jsonl, tensorboard/, checkpoints/<env steps>/,
learning_curve.png, and final.json once finished.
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
from morpholander_jax.train import eval_summary
from morpholander_jax.train.checkpoint import FORMAT, Checkpoints
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.devices import check_devices, init_distributed, process_folder, replicated, worlds_sharded
from morpholander_jax.train.interval import member, run_interval
from morpholander_jax.train.logger import RunLogger, keep_rows_until, read_metrics
from morpholander_jax.train.plan import eval_steps, plan, total_env_steps
from morpholander_jax.train.plots import learning_curve
from morpholander_jax.train.ppo import Carry, Trainer, env_steps, hyper_of, structure
from morpholander_jax.train.progress import Progress


@functools.lru_cache(maxsize=4)
def trainer_for(structure_cfg: TrainConfig) -> Trainer:
    """One trainer per program structure and process: its compiled programs serve every later
    run of that structure (a sweep's groups, a resume in the same process)."""
    return Trainer(structure_cfg)


def finished_summary(out: pathlib.Path, total: int) -> dict | None:
    """final.json of a run whose last checkpoint is the plan's end, else None."""
    final, ckdir = out / "final.json", out / "checkpoints"
    if not (final.is_file() and ckdir.is_dir()):
        return None
    ckpts = Checkpoints(ckdir)
    try:
        return json.loads(final.read_text()) if ckpts.latest_step() == total else None
    finally:
        ckpts.close()


def check_resumable(out: pathlib.Path) -> None:
    """ValueError if the run's latest checkpoint cannot be resumed by this version."""
    if not (out / "checkpoints").is_dir():
        return
    ckpts = Checkpoints(out / "checkpoints")
    try:
        step = ckpts.latest_step()
        if step is not None and ckpts.meta(step)["format"] != FORMAT:
            raise ValueError(f"{out}: checkpoint {step} has format {ckpts.meta(step)['format']}: "
                             f"it exports, but resumes only with the version that wrote it")
    finally:
        ckpts.close()


def _host(tree):
    """Member 0 of a [K, ...] device tree, as numpy (a replicated leaf from this process's copy)."""
    def one(x):
        x = x if x.is_fully_addressable else x.addressable_data(0)
        return np.asarray(jax.device_get(x))[0]
    return jax.tree.map(one, tree)


def _device(tree, sharding):
    """A member's host tree as a K = 1 device tree laid out by `sharding`; an empty leaf
    replicated, as the programs lay out their empty outputs (and so expect them back)."""
    def put(x):
        x = np.asarray(x)[None]
        return jax.device_put(x, sharding if x.size else replicated(sharding.mesh))
    return jax.tree.map(put, tree)


def _member_shapes(tree):
    return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), tree)


class _Run:
    """The driver's state between evaluations: position, wall clock, files."""

    def __init__(self, cfg: TrainConfig, out: pathlib.Path, show: bool):
        self.cfg, self.out = cfg, out
        self.stages = plan(cfg)
        self.evals = eval_steps(cfg, self.stages)  # (stage, step) after each interval
        self.trainer = trainer_for(structure(cfg))
        self.hyper = self.trainer.put_hyper(hyper_of([cfg]))
        self.ckpts = Checkpoints(out / "checkpoints", cfg.keep_checkpoints)
        self.logger: RunLogger | None = None  # opened once `restore` has cut metrics.jsonl back
        self.done, self.wall0, self.train_s = 0, 0.0, 0.0  # intervals done; seconds before this process
        self.t0 = time.time()
        self.last: dict = {}
        self.show = show

    def wall(self) -> float:
        return self.wall0 + time.time() - self.t0

    def step(self) -> int:
        return self.evals[self.done - 1][1] if self.done else 0

    def stage(self) -> int:
        return self.evals[self.done - 1][0] if self.done else 0

    def fresh(self) -> Carry:
        ts = self.trainer.init(self.hyper)
        return self.trainer.start(0, ts, self.hyper)

    def restore(self) -> Carry | None:
        """The latest checkpoint's carry (its position, wall clock and rows kept), or None."""
        step = self.ckpts.latest_step()
        if step is None:
            keep_rows_until(self.out / "metrics.jsonl", -1)
            return None
        meta = self.ckpts.meta(step)
        self.done, self.wall0, self.train_s = meta["evals_done"], meta["wall_s"], meta["train_s"]
        shapes = self.trainer.carry_shapes(meta["stage"], self.hyper)
        ts = self.ckpts.restore(step, _member_shapes(shapes.train))
        key, env = self.ckpts.restore_run(step, _member_shapes(shapes.key), _member_shapes(shapes.env))
        rows = keep_rows_until(self.out / "metrics.jsonl", step)
        self.last = rows[-1] if rows and rows[-1]["step"] == step else {}
        m = self.trainer.mesh
        ts = _device(ts, replicated(m))
        if env is None:  # a multi-process run keeps no worlds: the stage's fresh ones
            return self.trainer.start(meta["stage"], ts, self.hyper)
        return Carry(train=ts, env=_device(env, worlds_sharded(m)), key=_device(key, replicated(m)))

    def evaluate(self, stage: int, carry: Carry, progress: Progress, training: dict, save: bool = True) -> None:
        """Evaluate, log the row, then checkpoint the carry at the current position."""
        name = self.stages[stage].name
        with progress.phase(f"evaluating {self.cfg.ppo.num_eval_envs} worlds at {self.step()} env steps"):
            t0 = time.perf_counter()
            per_world = jax.device_get(self.trainer.evaluate(stage, carry.train, self.hyper))
            per_world = {k: np.asarray(v)[0] for k, v in per_world.items()}
            metrics = eval_summary.summarize(per_world, time.perf_counter() - t0, self.cfg.env)
        self.last = self.logger.log(self.step(), self.wall(), {**training, **metrics}, stage=name)
        progress.show_row(self.last)
        if not save:
            return
        state = _host(carry.train)
        assert env_steps(state) == self.step(), (env_steps(state), self.step())
        env = _host(carry.env) if jax.process_count() == 1 else None
        self.ckpts.save(self.step(), state, {"stage": stage, "stage_name": name, "evals_done": self.done,
                                             "wall_s": self.wall(), "train_s": self.train_s,
                                             "eval": eval_summary.for_checkpoint(metrics)},
                        key=_host(carry.key), env=env)

    def close(self):
        if self.logger is not None:
            self.logger.close()
        self.ckpts.close()


def train(cfg: TrainConfig, out: pathlib.Path, resume: bool = False, show_progress: bool = True) -> dict:
    """Train (or continue) the run in `out`; returns the final summary (also final.json)."""
    init_distributed(cfg)
    out = process_folder(pathlib.Path(out))
    check_devices(cfg)
    total = total_env_steps(cfg, plan(cfg))
    if resume and (summary := finished_summary(out, total)) is not None:
        print(f"{out}: finished already ({total} env steps, final.json); nothing to do", file=sys.stderr)
        return summary
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        (out / "config.json").write_text(to_json(cfg))
    if resume:
        check_resumable(out)
    run = _Run(cfg, out, show_progress)
    progress = Progress(total, 0, show_progress)
    run.trainer.phase = progress.phase
    try:
        carry = run.restore() if resume else None
        run.logger = RunLogger(out)
        progress.bar.update(run.step())
        if carry is None:
            carry = run.fresh()
        stage = run.stage()
        run.trainer.prepare(stage, carry, run.hyper)
        if run.last.get("step") != run.step():  # the initial evaluation, or one lost with its process
            run.evaluate(stage, carry, progress, {}, save=run.ckpts.latest_step() != run.step())
        per_epoch = run.stages[stage].steps_per_epoch * cfg.ppo.env_steps_per_training_step
        while run.done < len(run.evals):
            next_stage, _ = run.evals[run.done]
            if next_stage != stage:
                stage = next_stage
                carry = run.trainer.start(stage, carry.train, run.hyper)
                run.trainer.prepare(stage, carry, run.hyper)
                per_epoch = run.stages[stage].steps_per_epoch * cfg.ppo.env_steps_per_training_step
            carry, metrics, seconds = run_interval(run.trainer, stage, carry, run.hyper,
                                                   lambda: progress.advance(per_epoch))
            run.done += 1
            run.train_s += seconds
            training = member(metrics, 0)
            training.update({"training/sps": run.stages[stage].steps_per_eval * cfg.ppo.env_steps_per_training_step
                             / seconds, "training/walltime": run.train_s})
            run.evaluate(stage, carry, progress, training)
    finally:
        progress.close()
        run.close()
    summary = {"env_steps": run.step(), "wall_s": round(run.wall(), 1), "train_s": round(run.train_s, 1),
               "device": jax.devices()[0].device_kind, "devices": run.trainer.devices,
               "final_metrics": {k: v for k, v in run.last.items() if k.startswith("eval/") or k == "training/sps"}}
    (out / "final.json").write_text(json.dumps(summary, indent=2))
    if read_metrics(out / "metrics.jsonl"):
        learning_curve(out)
    return summary
