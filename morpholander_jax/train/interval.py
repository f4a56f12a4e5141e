"""One evaluation interval: the stage's `epochs_per_eval` epochs, dispatched back to back.

Epoch e + 1 is queued before epoch e's metrics are read, so the device never waits for the host
between epochs; `on_epoch()` runs as each epoch's metrics arrive (the progress bar).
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


def _means(acc: dict, epochs: int) -> dict:
    """name -> [K]: training/* averaged over epochs, episode/* over the episodes that ended."""
    n = acc["episodes"]
    out = {k: v / epochs for k, v in acc.items() if k.startswith("training/")}
    out.update({k: v / np.maximum(n, 1) for k, v in acc.items() if k.startswith("episode/")})
    out["episodes"] = n
    return out


def run_interval(trainer: Trainer, stage: int, carry: Carry, hyper: Hyper, on_epoch=lambda: None):
    """-> (carry, metrics name -> [K] (host), training seconds). The stage's programs must be
    compiled (`trainer.prepare`), so the seconds are training alone."""
    epochs = trainer.stages[stage].epochs_per_eval
    t0 = time.perf_counter()
    acc, pending = None, None
    for _ in range(epochs):
        carry, metrics = trainer.epoch(stage, carry, hyper)
        if pending is not None:
            acc = _fold(acc, jax.device_get(pending))
            on_epoch()
        pending = metrics
    acc = _fold(acc, jax.device_get(pending))
    on_epoch()
    jax.block_until_ready(carry)
    return carry, _means(acc, epochs), time.perf_counter() - t0


def member(metrics: dict, k: int) -> dict:
    """Member k's floats of name -> [K] metrics."""
    return {name: float(np.asarray(v)[k]) for name, v in metrics.items()}
