"""Training metrics: a progress bar, metrics.jsonl and TensorBoard event files in the run folder."""
from __future__ import annotations

import json
import math
import pathlib
import time

import numpy as np
from tqdm import tqdm

try:  # brax depends on tensorboardX; the GPU image may lack it
    from tensorboardX import SummaryWriter
except ImportError:  # pragma: no cover - exercised only where tensorboardX is missing
    SummaryWriter = None


def _scalar(value):
    value = np.asarray(value)
    return float(value.mean()) if value.size else math.nan


class RunLogger:
    def __init__(self, out: pathlib.Path, total_steps: int, start_step: int = 0, show: bool = True):
        self.out = pathlib.Path(out)
        self._jsonl = open(self.out / "metrics.jsonl", "a")
        self._tb = SummaryWriter(str(self.out / "tensorboard")) if SummaryWriter else None
        self._bar = tqdm(total=total_steps, initial=start_step, unit="step", unit_scale=True, disable=not show,
                         dynamic_ncols=True, desc="train")
        self._t0 = time.time()
        self.step = start_step

    def log(self, step: int, metrics: dict, **extra) -> dict:
        step = max(int(step), self.step)
        row = {"step": step, "wall_s": round(time.time() - self._t0, 3), **extra,
               **{k: _scalar(v) for k, v in metrics.items()}}
        self._jsonl.write(json.dumps(row) + "\n")
        self._jsonl.flush()
        if self._tb is not None:
            for k, v in row.items():
                if isinstance(v, float) and math.isfinite(v):
                    self._tb.add_scalar(k, v, step)
            self._tb.flush()
        self._bar.update(step - self.step)
        sps = row.get("training/sps")
        post = {"sps": f"{sps:.3g}"} if sps is not None else {}
        if "eval/episode_reward" in row:
            post["reward"] = f"{row['eval/episode_reward']:.1f}"
        if "eval/episode_landing_error_cm" in row:
            post["err_cm"] = f"{row['eval/episode_landing_error_cm']:.2f}"
        self._bar.set_postfix(post)
        self.step = step
        return row

    def close(self):
        self._bar.close()
        self._jsonl.close()
        if self._tb is not None:
            self._tb.close()


def read_metrics(path: pathlib.Path) -> list[dict]:
    return [json.loads(line) for line in pathlib.Path(path).read_text().splitlines() if line.strip()]
