"""Training metrics in the run folder: metrics.jsonl (one row per evaluation) and TensorBoard.

A row is one write of one line; a process killed (or a disk filled) mid-write leaves at most its
last line cut short, which `read_metrics` drops. A resume rewrites the file (atomically) without
the rows after its checkpoint, so a row is never appended after a cut one.
"""
from __future__ import annotations

import json
import math
import os
import pathlib
import time

import numpy as np

from morpholander_jax.files import atomic_write

try:  # brax depends on tensorboardX; the GPU image may lack it
    from tensorboardX.event_file_writer import EventsWriter
    from tensorboardX.proto.event_pb2 import Event
    from tensorboardX.summary import scalar
except ImportError:  # pragma: no cover - exercised only where tensorboardX is missing
    EventsWriter = None


def _scalar(value):
    value = np.asarray(value)
    return float(value.mean()) if value.size else math.nan


class _Events:
    """TensorBoard scalars, written by the caller's thread and flushed once per row. (tensorboardX's
    SummaryWriter writes from a thread of its own and flushes again at exit: a full disk would be
    reported by that thread and at exit, and never to the run, which names the file.)"""

    def __init__(self, folder: pathlib.Path):
        folder.mkdir(parents=True, exist_ok=True)
        self._writer = EventsWriter(str(folder / "events"))
        self.path = folder

    def add(self, step: int, row: dict) -> None:
        now = time.time()
        for k, v in row.items():
            if isinstance(v, float) and math.isfinite(v):
                self._writer.write_event(Event(wall_time=now, step=step, summary=scalar(k, v)))
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()


class RunLogger:
    def __init__(self, out: pathlib.Path, tensorboard: bool = True):
        self.out = pathlib.Path(out)
        # unbuffered, appending: a row is one write() (at most the last one is cut short), and
        # nothing is left in a buffer to fail again at close
        self._jsonl = os.open(self.out / "metrics.jsonl", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        self._tb = _Events(self.out / "tensorboard") if EventsWriter and tensorboard else None

    def log(self, step: int, wall_s: float, metrics: dict, **extra) -> dict:
        row = {"step": int(step), "wall_s": round(wall_s, 3), **extra, **{k: _scalar(v) for k, v in metrics.items()}}
        data = (json.dumps(row) + "\n").encode()
        try:
            while data:
                data = data[os.write(self._jsonl, data):]
        except OSError as exc:  # names no file
            raise OSError(exc.errno, exc.strerror, str(self.out / "metrics.jsonl")) from exc
        if self._tb is not None:
            try:
                self._tb.add(step, row)
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror, str(self._tb.path)) from exc
        return row

    def close(self):
        os.close(self._jsonl)
        if self._tb is not None:
            self._tb.close()


def read_metrics(path: pathlib.Path) -> list[dict]:
    """The rows; a last line cut short by a write that never finished is dropped (ValueError for
    any other line that is not JSON)."""
    text = pathlib.Path(path).read_text()
    lines = text.splitlines()
    rows = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1 and not text.endswith("\n"):
                break
            raise ValueError(f"{path}: line {i + 1} is not JSON") from None
    return rows


def keep_rows_until(path: pathlib.Path, step: int) -> list[dict]:
    """Drop the rows after `step` (logged past the checkpoint a run resumes from); the kept rows."""
    path = pathlib.Path(path)
    if not path.is_file():
        return []
    rows = [r for r in read_metrics(path) if r["step"] <= step]
    with atomic_write(path) as f:
        f.write("".join(json.dumps(r) + "\n" for r in rows).encode())
    return rows
