"""Checkpoints of the full training state with orbax, one per evaluation, keyed by env steps.

Each checkpoint holds brax's TrainingState (policy, value, normaliser, optimizer state, step
count) and a JSON record of where the run stands in its curriculum plan. orbax writes a
checkpoint into a temporary folder and renames it when complete, so a run killed mid-write
leaves the previous checkpoints intact and no partial one is ever listed.
"""
from __future__ import annotations

import pathlib

import jax
import numpy as np
import orbax.checkpoint as ocp

FORMAT = 1


class Checkpoints:
    def __init__(self, directory: pathlib.Path, keep: int = 3):
        self.directory = pathlib.Path(directory).resolve()
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
        self._manager = ocp.CheckpointManager(self.directory, options=options)

    def save(self, env_steps: int, state, meta: dict) -> None:
        """state: an unreplicated TrainingState (host arrays); meta: JSON-able run position."""
        meta = dict(meta, format=FORMAT, env_steps=int(env_steps))
        self._manager.save(int(env_steps), args=ocp.args.Composite(
            state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)), force=True)
        self._manager.wait_until_finished()

    def steps(self) -> list[int]:
        return sorted(self._manager.all_steps())

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def meta(self, step: int) -> dict:
        meta = self._manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
        if meta.get("format") != FORMAT:
            raise ValueError(f"checkpoint {self.directory / str(step)} has format {meta.get('format')}, "
                             f"this version reads {FORMAT}")
        return meta

    def restore(self, step: int, template=None):
        """The TrainingState saved at `step`, with the structure and dtypes of `template` (None:
        orbax's nested dicts of arrays)."""
        if template is not None:
            template = jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype), template)
        out = self._manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(template)))
        return out["state"]

    def close(self) -> None:
        self._manager.close()
