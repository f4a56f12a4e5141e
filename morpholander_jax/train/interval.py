"""One evaluation interval: the stage's `epochs_per_eval` epochs, one after another.

Epoch e + 1 is dispatched once epoch e's metrics have arrived, so that a stop request (train/stop.py)
seen then stops the run after at most the one epoch under way; the device waits for the host
between epochs only for that hand-over (about a millisecond against an epoch of seconds).
`on_epoch()` runs as each epoch's metrics arrive (the progress bar). A stopped interval goes on
later from its carry and running sums (`run_interval(start=..., sums=...)`) to the metrics it
would have had.
"""
from __future__ import annotations

import time

import jax
import numpy as np

from morpholander_jax.train.ppo import Carry, Hyper, Trainer


def _fold(acc: dict | None, metrics: dict) -> dict:
    """Running totals over epochs: sums of the episode sums, and of the per-epoch loss means."""
    metrics = {k: np.asarray(v, np.float64) for k, v in metrics.items()}
    return metrics if acc is None else {k: acc[k] + metrics[k] for k in acc}


def means(acc: dict, epochs: int) -> dict:
    """name -> [K]: training/* averaged over epochs, episode/* over the episodes that ended."""
    n = acc["episodes"]
    out = {k: v / epochs for k, v in acc.items() if k.startswith("training/")}
    out.update({k: v / np.maximum(n, 1) for k, v in acc.items() if k.startswith("episode/")})
    out["episodes"] = n
    return out


def run_interval(trainer: Trainer, stage: int, carry: Carry, hyper: Hyper, on_epoch=lambda: None,
                 start: int = 0, sums: dict | None = None, stop=lambda: False):
    """Epochs `start`.. of the stage's interval, until it ends or `stop()` before an epoch ->
    (carry, running sums name -> [K] (host, float64), epochs done in the interval, training
    seconds); `means(sums, epochs)` are the interval's metrics. The stage's programs must be
    compiled (`trainer.prepare`), so the seconds are training alone."""
    t0, done = time.perf_counter(), start
    for _ in range(start, trainer.stages[stage].epochs_per_eval):
        if stop():
            break
        carry, metrics = trainer.epoch(stage, carry, hyper)
        sums = _fold(sums, jax.device_get(metrics))
        done += 1
        on_epoch()
    jax.block_until_ready(carry)
    return carry, sums, done, time.perf_counter() - t0


def member(metrics: dict, k: int) -> dict:
    """Member k's floats of name -> [K] metrics."""
    return {name: float(np.asarray(v)[k]) for name, v in metrics.items()}
