"""Run a sweep: members grouped by program structure, each group trained batched, then evaluated.

Folder: sweep.json (the resolved sweep), members/<id>/ (a run folder each: config.json,
values.json, metrics.jsonl, checkpoints/, learning_curve.png, eval/ from the paper's evaluation protocol,
row.json once finished), groups.json (wall-clock per group and, with compare_sequential, the
batched against sequential times), sweep.csv, sweep.md, sweep.png and curves.png (the members'
learning curves).

Resume (the sweep run again into its folder): a member with row.json is finished and skipped; a
member listed in groups.json finished training (its final checkpoint is saved) and is only
evaluated; any other member is trained again from the start, batched with the other untrained
members of its group (a member trains the same in any batch).
"""
from __future__ import annotations

import json
import os
import pathlib
import shutil
import time

import jax
import numpy as np
from tqdm import tqdm

from morpholander_jax.config import ConfigError, to_dict, to_json
from morpholander_jax.envs.config import STAGES
from morpholander_jax.evaluate.protocol import evaluate
from morpholander_jax.export.from_run import run_policy
from morpholander_jax.sweep import report
from morpholander_jax.sweep.spec import SweepConfig, members
from morpholander_jax.train.checkpoint import Checkpoints
from morpholander_jax.train.curriculum import stage_at
from morpholander_jax.train.interval import member
from morpholander_jax.train.loop import Position, drive
from morpholander_jax.train.plan import eval_steps, plan
from morpholander_jax.train.plots import learning_curve
from morpholander_jax.train.ppo import Trainer, env_steps, hyper_of, structure
from morpholander_jax.train.run import trainer_for

MEMBER_PANELS = (("episode/sum_reward", "training episode return"),
                 ("episode/landing_error_cm", "training landing error [cm]"),
                 ("episode/success", "training success rate"), ("episode/crash", "training crash rate"))


def member_id(i: int) -> str:
    return f"m{i:03d}"


def _write_atomic(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def check_folder(sweep: SweepConfig, out: pathlib.Path) -> None:
    """A folder holding another sweep is not reused (ConfigError)."""
    saved = out / "sweep.json"
    if saved.is_file() and json.loads(saved.read_text()) != json.loads(to_json(sweep)):
        raise ConfigError(f"--out {out} holds a different sweep (sweep.json); use another --out")


def groups(sweep: SweepConfig) -> list[list[int]]:
    """Member indices grouped by program structure, in member order."""
    out: dict = {}
    for i, (_, cfg) in enumerate(members(sweep)):
        out.setdefault(structure(cfg), []).append(i)
    return list(out.values())


def _train_group(trainer: Trainer, cfgs, dirs, bar) -> tuple:
    """Train the members batched, one metrics.jsonl row per evaluation interval each (training
    episodes and losses; no evaluation between epochs) -> (learner [K], wall_s, interval_s)."""
    logs = [open(d / "metrics.jsonl", "w") for d in dirs]
    t0 = time.time()
    interval_s = []
    evals = eval_steps(cfgs[0], trainer.stages)

    def interval_done(stage: int, index: int, carry, metrics: dict, seconds: float) -> None:
        interval_s.append(round(seconds, 3))
        steps = evals[index][1]
        for k, f in enumerate(logs):
            row = {"step": steps, "wall_s": round(time.time() - t0, 3),
                   "stage": STAGES[stage_at(cfgs[k], steps)], **member(metrics, k)}
            f.write(json.dumps(row) + "\n")
            f.flush()
        bar.set_postfix(return_=f"{float(np.mean(metrics['episode/sum_reward'])):.1f}")

    try:
        hyper = trainer.put_hyper(hyper_of(cfgs))
        carry = trainer.start(0, trainer.init(hyper), hyper)
        trainer.prepare(0, carry, hyper, evaluate=False)
        carry, _, _, _ = drive(trainer, hyper, carry, 0, evals, Position(), interval_done,
                               on_epoch=lambda stage: bar.update(1), evaluate=False)
        ts = jax.block_until_ready(carry.train)
    finally:
        for f in logs:
            f.close()
    return ts, round(time.time() - t0, 2), interval_s


def _member(ts, k: int):
    """Member k's learner, on the host."""
    return jax.tree.map(lambda x: np.asarray(x)[k], jax.device_get(ts))


def _save(directory: pathlib.Path, state, trainer: Trainer, cfg) -> None:
    """The member's final learner (no worlds: a sweep resumes by training a member again)."""
    ckpts = Checkpoints(directory)
    try:
        at = stage_at(cfg, env_steps(state))
        ckpts.save(env_steps(state), state, {"stage": at, "stage_name": STAGES[at],
                                             "evals_done": sum(s.evals for s in trainer.stages)})
    finally:
        ckpts.close()


def _evaluate_member(mid: str, values: dict, directory: pathlib.Path, sweep: SweepConfig, group_log: list) -> None:
    """The paper's evaluation protocol on a trained member's final checkpoint; writes its row.json."""
    entry = next(e for e in group_log if mid in e["members"])  # a member is trained in one group only
    learning_curve(directory, panels=MEMBER_PANELS)
    t0 = time.time()
    policy = run_policy(directory)
    results = evaluate(policy, str(directory), sweep.protocol, directory / "eval", show_progress=False)
    last = json.loads((directory / "metrics.jsonl").read_text().splitlines()[-1])
    row = report.row(mid, values, results, last, policy.header["source"]["env_steps"], entry["batched_wall_s"],
                     len(entry["members"]), round(time.time() - t0, 2))
    _write_atomic(directory / "row.json", json.dumps(row))


def run_sweep(sweep: SweepConfig, out: pathlib.Path, show_progress: bool = True) -> list[dict]:
    """Train and evaluate every unfinished member; write the tables. Returns the rows."""
    out = pathlib.Path(out)
    check_folder(sweep, out)
    listed = members(sweep)
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "sweep.json", to_json(sweep))
    dirs = [out / "members" / member_id(i) for i in range(len(listed))]
    log_path = out / "groups.json"
    group_log = json.loads(log_path.read_text()) if log_path.is_file() else []
    trained = {m for entry in group_log for m in entry["members"]}
    todo = [[i for i in g if member_id(i) not in trained] for g in groups(sweep)]
    todo = [g for g in todo if g]
    total = sum(sum(s.epochs for s in plan(listed[g[0]][1])) * (1 + (sweep.compare_sequential and len(g) > 1) * len(g))
                for g in todo)
    bar = tqdm(total=total, desc="sweep", unit="epoch", disable=not show_progress, dynamic_ncols=True)
    try:
        for g in todo:
            cfgs = [listed[i][1] for i in g]
            for i in g:
                shutil.rmtree(dirs[i], ignore_errors=True)  # a member cut short starts over
                dirs[i].mkdir(parents=True)
                (dirs[i] / "config.json").write_text(to_json(listed[i][1]))
                (dirs[i] / "values.json").write_text(json.dumps(listed[i][0]))
            bar.set_description(f"sweep: {len(g)} members batched")
            trainer = trainer_for(structure(cfgs[0]))
            ts, wall, interval_s = _train_group(trainer, cfgs, [dirs[i] for i in g], bar)
            entry = {"members": [member_id(i) for i in g], "batched_wall_s": wall, "batched_interval_s": interval_s,
                     "device": jax.devices()[0].device_kind, "worlds_per_member": cfgs[0].ppo.num_envs}
            for k, i in enumerate(g):
                _save(dirs[i] / "checkpoints", _member(ts, k), trainer, cfgs[k])
            if sweep.compare_sequential and len(g) > 1:
                bar.set_description("sweep: the same members one by one")
                alone = []
                for k, i in enumerate(g):
                    alone_dir = dirs[i] / "alone"
                    alone_dir.mkdir()
                    ts1, wall1, _ = _train_group(trainer, [cfgs[k]], [alone_dir], bar)
                    _save(alone_dir / "checkpoints", _member(ts1, 0), trainer, cfgs[k])
                    alone.append(wall1)
                entry.update(sequential_wall_s=round(sum(alone), 2), sequential_member_s=alone,
                             speedup=round(sum(alone) / wall, 2))
            group_log.append(entry)
            _write_atomic(log_path, json.dumps(group_log, indent=2))
        for i in range(len(listed)):
            if not (dirs[i] / "row.json").is_file():
                bar.set_description(f"sweep: evaluating {member_id(i)}")
                _evaluate_member(member_id(i), listed[i][0], dirs[i], sweep, group_log)
    finally:
        bar.close()
    rows = [json.loads((d / "row.json").read_text()) for d in dirs if (d / "row.json").is_file()]
    keys = [k for k in listed[0][0]] if listed else []
    report.write(out, rows, keys, sweep.protocol.experiments, group_log, to_dict(sweep),
                 {member_id(i): dirs[i] / "metrics.jsonl" for i in range(len(listed))})
    return rows
