"""Training metrics in the run folder: metrics.jsonl (one row per evaluation) and TensorBoard."""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np

try:  # brax depends on tensorboardX; the GPU image may lack it
    from tensorboardX import SummaryWriter
except ImportError:  # pragma: no cover - exercised only where tensorboardX is missing
    SummaryWriter = None


def _scalar(value):
    value = np.asarray(value)
    return float(value.mean()) if value.size else math.nan


class RunLogger:
    def __init__(self, out: pathlib.Path, tensorboard: bool = True):
        self.out = pathlib.Path(out)
        self._jsonl = open(self.out / "metrics.jsonl", "a")
        self._tb = SummaryWriter(str(self.out / "tensorboard")) if SummaryWriter and tensorboard else None

    def log(self, step: int, wall_s: float, metrics: dict, **extra) -> dict:
        row = {"step": int(step), "wall_s": round(wall_s, 3), **extra, **{k: _scalar(v) for k, v in metrics.items()}}
        self._jsonl.write(json.dumps(row) + "\n")
        self._jsonl.flush()
        if self._tb is not None:
            for k, v in row.items():
                if isinstance(v, float) and math.isfinite(v):
                    self._tb.add_scalar(k, v, step)
            self._tb.flush()
        return row

    def close(self):
        self._jsonl.close()
        if self._tb is not None:
            self._tb.close()


def read_metrics(path: pathlib.Path) -> list[dict]:
    return [json.loads(line) for line in pathlib.Path(path).read_text().splitlines() if line.strip()]


def keep_rows_until(path: pathlib.Path, step: int) -> list[dict]:
    """Drop the rows after `step` (logged past the checkpoint a run resumes from); the kept rows."""
    path = pathlib.Path(path)
    if not path.is_file():
        return []
    rows = [r for r in read_metrics(path) if r["step"] <= step]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
    tmp.replace(path)
    return rows
