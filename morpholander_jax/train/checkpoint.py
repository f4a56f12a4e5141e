"""Checkpoints of the full training state with orbax, one per evaluation, keyed by env steps.

Each checkpoint holds `state` (the learner: policy, value, normaliser, optimizer state, step
count), `run` (the training key and, in a one-process run, the worlds' state as a flat list of
leaves, so that a resumed run continues exactly) and `meta` (JSON: the run's position in its
plan, the elapsed wall time and the evaluation's summary). A run stopped by a signal between two
evaluations also leaves a checkpoint there, without an evaluation (train/run.py).

Writing: orbax writes a checkpoint into a temporary folder (`<step>.orbax-checkpoint-tmp`) and
renames it when complete, so a process killed mid-write leaves the earlier checkpoints intact and
no partial one is listed; the training process removes such folders when it opens the run
(`clean`). Kept: the latest `keep` evaluated checkpoints, the best by `rank` and the newest.
A write that fails (a full disk) raises OSError naming the checkpoint's folder.

Reading: a checkpoint that does not restore (cut or missing files, a layout of another config)
raises `Unreadable`, one line naming its folder and why. `pick` takes the newest (or best) that
restores, names each one it skips, and never deletes them: a skipped checkpoint is never pruned,
and is moved aside to `<step>.unreadable` only when the run writes that step again.
"""
from __future__ import annotations

import math
import pathlib
import sys

import jax
import numpy as np
import orbax.checkpoint as ocp

from morpholander_jax.train.orbax_reports import drop_late_reports, one_line, quiet, write_error

# 1: the learner and position only; 2: `stage` the plan's, worlds without their episode's stage
# (both exportable, not resumable); 3: `stage` the curriculum's (envs.STAGES index); 4: the
# learner holds its policy's moving average (train/ppo.py `TrainState.policy_average`)
FORMAT = 4
READABLE = (1, 2, 3, FORMAT)
SELECTIONS = ("best", "latest")


class Unreadable(ValueError):
    """A checkpoint that does not restore (or not as this run's); the message is one line."""


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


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


def _name(path) -> str:
    """A leaf's path as orbax names it: dict keys, attribute names and sequence indices."""
    return "/".join(str(getattr(k, "key", getattr(k, "name", getattr(k, "idx", k)))) for k in path)


def conform(saved, template, where: str = ""):
    """`saved` (orbax's nested dicts, as restored without a template) rebuilt as `template`'s
    tree (arrays or ShapeDtypeStructs); ValueError naming the first leaf missing, extra, or of
    another shape or dtype. orbax itself would pad or cut a numpy leaf to a template's shape."""
    have = {_name(p): np.asarray(x) for p, x in jax.tree_util.tree_flatten_with_path(saved)[0]}
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for p, t in paths:
        name, shape, dtype = _name(p), tuple(np.shape(t)), np.dtype(t.dtype)
        if not math.prod(shape):  # never saved
            leaves.append(np.zeros(shape, dtype))
            continue
        if name not in have:
            raise ValueError(f"{where}{name} is missing")
        x = have.pop(name)
        if x.shape != shape or x.dtype != dtype:
            raise ValueError(f"{where}{name} is {x.dtype}{list(x.shape)}, this run's is {dtype}{list(shape)}")
        leaves.append(x)
    if have:
        raise ValueError(f"{where}{min(have)} is not in this run's layout")
    return jax.tree_util.tree_unflatten(treedef, leaves)


class Checkpoints:
    """A run's checkpoints folder. read_only: look, never write (export, eval, the resume's
    search); clean: remove the temporary folders of writes that never finished (only the process
    that trains the run may: another's write may be under way)."""

    def __init__(self, directory: pathlib.Path, keep: int = 3, read_only: bool = False, clean: bool = False,
                 warn=_stderr):
        self.directory = pathlib.Path(directory).resolve()
        self.keep = keep
        self.warn = warn
        self.unreadable: dict[int, str] = {}  # step -> why, of the checkpoints `pick` skipped
        options = ocp.CheckpointManagerOptions(
            create=not read_only, read_only=read_only, cleanup_tmp_directories=clean and not read_only,
            save_interval_steps=0 if read_only else 1,  # orbax warns of the 1 a reader cannot use
            enable_async_checkpointing=False, lightweight_initialize=True)
        with quiet():
            self._manager = ocp.CheckpointManager(self.directory, options=options)

    def path(self, step: int) -> pathlib.Path:
        return self.directory / str(step)

    def save(self, env_steps: int, state, meta: dict, key=None, env=None) -> None:
        """state: the learner (host arrays); meta: JSON-able; key, env: the run's key and worlds.
        OSError naming the checkpoint if it cannot be written; the earlier ones stay as they were."""
        step = int(env_steps)
        meta = dict(meta, format=FORMAT, env_steps=step, env_saved=env is not None)
        run = {"key": np.asarray(key)} if key is not None else {}
        if env is not None:
            run["env"] = _flat(env)
        items = dict(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta))
        if run:
            items["run"] = ocp.args.StandardSave(run)
        if step in self.unreadable:
            self._set_aside(step)
        try:
            with quiet():
                self._manager.save(step, args=ocp.args.Composite(**items), force=True)
                self._manager.wait_until_finished()
        except Exception as exc:
            drop_late_reports()
            raise write_error(exc, self.path(step)) from exc
        self.prune()

    def _set_aside(self, step: int) -> None:
        """Move an unreadable checkpoint out of the way of a new one at its step (kept, unlisted)."""
        target, n = self.directory / f"{step}.unreadable", 1
        while target.exists():
            n += 1
            target = self.directory / f"{step}.unreadable.{n}"
        self.path(step).rename(target)
        self._manager.reload()
        self.warn(f"{self.unreadable.pop(step)}: moved to {target} to make room for the new one")

    def prune(self) -> None:
        """Delete what is no longer kept: of the checkpoints whose meta reads, all but the latest
        `keep` with an evaluation, the best and the newest. A checkpoint that does not read, or
        that a restore skipped, is never deleted (nor counted as one of the latest)."""
        metas = self.metas()
        if not metas:
            return
        evaluated = [s for s in sorted(metas) if not metas[s].get("epochs")]
        keep = set(evaluated[-self.keep:]) | {max(metas), self.best_step(metas)}
        for s in sorted(metas):
            if s not in keep:
                self._manager.delete(s)

    def steps(self) -> list[int]:
        return sorted(self._manager.all_steps())

    def latest_step(self) -> int | None:
        steps = self.steps()
        return steps[-1] if steps else None

    def _read(self, step: int, **items) -> dict:
        """orbax's restore of `items`; Unreadable naming the checkpoint if it fails."""
        try:
            with quiet():
                return self._manager.restore(step, args=ocp.args.Composite(**items))
        except Exception as exc:
            drop_late_reports()
            raise Unreadable(f"checkpoint {self.path(step)} does not restore: {'+'.join(items)}: "
                             f"{one_line(exc)}") from None

    def meta(self, step: int) -> dict:
        meta = self._read(step, meta=ocp.args.JsonRestore())["meta"]
        if not isinstance(meta, dict) or meta.get("format") not in READABLE:
            got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
            raise Unreadable(f"checkpoint {self.path(step)} has format {got}, this version reads {FORMAT}")
        return meta

    def metas(self, skip: bool = False) -> dict[int, dict]:
        """step -> meta of every listed checkpoint whose meta reads and that no restore skipped;
        skip: a meta that does not read skips its checkpoint (named through `warn`)."""
        out = {}
        for s in self.steps():
            if s in self.unreadable:
                continue
            try:
                out[s] = self.meta(s)
            except Unreadable as exc:
                if skip:
                    self._skip(s, exc)
        return out

    def best_step(self, metas: dict | None = None) -> int | None:
        metas = self.metas() if metas is None else metas
        ranked = [(r, s) for s, m in metas.items() if (r := rank(m)) is not None]
        return max(ranked)[1] if ranked else None

    def _skip(self, step: int, exc: Unreadable) -> None:
        self.unreadable[step] = str(exc)
        self.warn(f"{exc}; skipped (left as it is)")

    def _first(self, load, order):
        """(step, load(step)) of the first of `order` that restores, or None; each one that does
        not is skipped."""
        for s in order:
            if s in self.unreadable:
                continue
            try:
                return s, load(s)
            except Unreadable as exc:
                self._skip(s, exc)
        return None

    def pick(self, which, load):
        """(step, how it was chosen, load(step)) for 'best', 'latest' or a step: the best or the
        newest checkpoint that restores (`load` raises Unreadable for one that does not), each one
        skipped named through `warn`. FileNotFoundError without checkpoints; ValueError, one line,
        if none restores (then nothing else is said) or the step asked for does not exist or does
        not restore."""
        steps = self.steps()
        if not steps:
            raise FileNotFoundError(f"{self.directory}: no checkpoint")
        if which not in SELECTIONS:
            if which not in steps:
                raise ValueError(f"{self.directory}: no checkpoint at step {which} (have {steps})")
            return which, f"step {which}", load(which)
        said, warn = [], self.warn
        self.warn = said.append  # told only if one restores
        try:
            found, how = None, "latest"
            if which == "best":
                metas = self.metas(skip=True)
                ranked = sorted(((r, s) for s, m in metas.items() if (r := rank(m)) is not None), reverse=True)
                if (found := self._first(load, [s for _, s in ranked])) is not None:
                    e = metas[found[0]]["eval"]
                    how = (f"best of {len(steps)} by evaluation: {e['landed_fraction']:.2f} landed, "
                           f"landing score {e['landing_score_cm']:.1f} cm")
                else:
                    how = ("latest (no checkpoint with an evaluation restores)" if ranked else
                           "latest (no checkpoint has an evaluation)")
            found = found or self._first(load, reversed(steps))
        finally:
            self.warn = warn
        if found is None:
            newest = self.unreadable[max(self.unreadable)]
            raise ValueError(f"{self.directory}: none of its {len(steps)} checkpoints restores (the newest: {newest})")
        for message in said:
            warn(message)
        return found[0], how, found[1]

    def select(self, which) -> tuple[int, str]:
        """(step, how it was chosen) for 'best', 'latest' or a step, as `pick` with the learner's restore."""
        return self.pick(which, self.restore)[:2]

    def restore(self, step: int, template=None):
        """The learner saved at `step`: orbax's nested dicts of arrays, or with `template`'s tree,
        shapes and dtypes (Unreadable if they differ)."""
        state = self._read(step, state=ocp.args.StandardRestore())["state"]
        if template is None:
            return state
        try:
            return conform(state, _shapes(template), "state/")
        except ValueError as exc:
            raise Unreadable(f"checkpoint {self.path(step)} is not this run's: {exc}") from None

    def restore_run(self, step: int, key_template, env_template, env_saved: bool = True):
        """(key, worlds' state or None) saved at `step`, shaped like the templates (Unreadable if
        they differ)."""
        template = {"key": key_template}
        if env_saved:
            template["env"] = _flat(env_template)
        saved = self._read(step, run=ocp.args.StandardRestore())["run"]
        try:
            run = conform(saved, _shapes(template), "run/")
        except ValueError as exc:
            raise Unreadable(f"checkpoint {self.path(step)} is not this run's: {exc}") from None
        return run["key"], (_unflat(run["env"], env_template) if env_saved else None)

    def close(self) -> None:
        self._manager.close()
