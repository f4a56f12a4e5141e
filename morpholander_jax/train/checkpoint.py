"""Checkpoints of the full training state with orbax, one per evaluation, keyed by env steps.

Each checkpoint holds `state` (the learner: policy, value, normaliser, optimizer state, step
count), `run` (the training key and, in a one-process run, the worlds' state as a flat list of
leaves, so that a resumed run continues exactly) and `meta` (JSON: the run's position in its
plan, the elapsed wall time and the evaluation's summary). Kept: the latest `keep` and the best
by `rank`. orbax writes a checkpoint into a temporary folder and renames it when complete, so a
run killed mid-write leaves the previous checkpoints intact and no partial one is listed.
"""
from __future__ import annotations

import math
import pathlib

import jax
import numpy as np
import orbax.checkpoint as ocp

FORMAT = 2  # 1: the learner and position only (exportable, not resumable)
SELECTIONS = ("best", "latest")


def rank(meta: dict) -> tuple | None:
    """The order of checkpoints for `best` (higher is better), None without an evaluation: the
    later curriculum stage, then more followers landed, then the lower landing score (the
    end-of-episode landing error with a crashed episode counted at the world's edge)."""
    e = meta.get("eval")
    if not e:
        return None
    landed, score = e.get("landed_fraction", math.nan), e.get("landing_score_cm", math.nan)
    if not (math.isfinite(landed) and math.isfinite(score)):
        return (meta["stage"], -math.inf, -math.inf)
    return (meta["stage"], landed, -score)


def parse_selection(text: str):
    """'best', 'latest' or an env step (int); ValueError otherwise."""
    if text in SELECTIONS:
        return text
    try:
        step = int(text)
    except ValueError:
        step = -1
    if step < 0:
        raise ValueError(f"--checkpoint must be best, latest or an env step, got {text!r}")
    return step


def _flat(tree) -> dict:
    """index -> leaf of every non-empty leaf (orbax cannot save an empty array)."""
    return {f"{i:05d}": x for i, x in enumerate(jax.tree.leaves(tree)) if math.prod(np.shape(x))}


def _unflat(flat: dict, template):
    """`template`'s tree from `_flat` output, its empty leaves made again."""
    leaves = [flat.get(f"{i:05d}", np.zeros(np.shape(t), t.dtype)) for i, t in enumerate(jax.tree.leaves(template))]
    return jax.tree.unflatten(jax.tree.structure(template), leaves)


def _shapes(tree):
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype if hasattr(x, "dtype") else
                                                       np.asarray(x).dtype), tree)


class Checkpoints:
    def __init__(self, directory: pathlib.Path, keep: int = 3):
        self.directory = pathlib.Path(directory).resolve()
        self.keep = keep
        options = ocp.CheckpointManagerOptions(create=True, enable_async_checkpointing=False)
        self._manager = ocp.CheckpointManager(self.directory, options=options)

    def save(self, env_steps: int, state, meta: dict, key=None, env=None) -> None:
        """state: the learner (host arrays); meta: JSON-able; key, env: the run's key and worlds."""
        meta = dict(meta, format=FORMAT, env_steps=int(env_steps), env_saved=env is not None)
        run = {"key": np.asarray(key)} if key is not None else {}
        if env is not None:
            run["env"] = _flat(env)
        items = dict(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta))
        if run:
            items["run"] = ocp.args.StandardSave(run)
        self._manager.save(int(env_steps), args=ocp.args.Composite(**items), force=True)
        self._manager.wait_until_finished()
        self._prune()

    def _prune(self) -> None:
        steps = self.steps()
        keep = set(steps[-self.keep:]) | {self.best_step()}
        for s in steps:
            if s not in keep:
                self._manager.delete(s)

    def steps(self) -> list[int]:
        return sorted(self._manager.all_steps())

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def meta(self, step: int) -> dict:
        meta = self._manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
        if meta.get("format") not in (1, FORMAT):
            raise ValueError(f"checkpoint {self.directory / str(step)} has format {meta.get('format')}, "
                             f"this version reads {FORMAT}")
        return meta

    def best_step(self) -> int | None:
        ranked = [(r, s) for s in self.steps() if (r := rank(self.meta(s))) is not None]
        return max(ranked)[1] if ranked else None

    def select(self, which) -> tuple[int, str]:
        """(step, how it was chosen) for 'best', 'latest' or a step (ValueError if there is none)."""
        steps = self.steps()
        if not steps:
            raise FileNotFoundError(f"{self.directory}: no checkpoint")
        if which == "latest":
            return steps[-1], "latest"
        if which == "best":
            best = self.best_step()
            if best is None:
                return steps[-1], "latest (no checkpoint has an evaluation)"
            e = self.meta(best)["eval"]
            return best, (f"best of {len(steps)} by evaluation: {e['landed_fraction']:.2f} landed, "
                          f"landing score {e['landing_score_cm']:.1f} cm")
        if which not in steps:
            raise ValueError(f"{self.directory}: no checkpoint at step {which} (have {steps})")
        return which, f"step {which}"

    def restore(self, step: int, template=None):
        """The learner saved at `step`, with the structure and dtypes of `template` (None: orbax's
        nested dicts of arrays)."""
        template = None if template is None else _shapes(template)
        return self._manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(template)))["state"]

    def restore_run(self, step: int, key_template, env_template):
        """(key, worlds' state or None) saved at `step`, shaped like the templates."""
        saved_env = self.meta(step)["env_saved"]
        template = {"key": key_template}
        if saved_env:
            template["env"] = _flat(env_template)
        run = self._manager.restore(step, args=ocp.args.Composite(
            run=ocp.args.StandardRestore(_shapes(template))))["run"]
        return run["key"], (_unflat(run["env"], env_template) if saved_env else None)

    def close(self) -> None:
        self._manager.close()
