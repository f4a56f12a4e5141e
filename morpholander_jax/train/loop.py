"""The stage loop, once: `drive` trains the plan's evaluation intervals from a position on.

`train` (one member: evaluations, checkpoints, resume and stop), `sweep` (K members batched:
rows per member) and `bench --train` (timed intervals) each call it with their own
`on_interval` hook, in the style of brax's `progress_fn`, and `on_epoch` (the progress bar).

A position is (evaluation intervals done, epochs done of the next one, their running metric
sums). Before its first interval a curriculum segment's worlds start from the learner
(`Trainer.start`) and its programs compile (`Trainer.prepare`); the carry handed to `drive` is
in segment `stage`, its programs compiled by the caller.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from morpholander_jax.train.interval import means, run_interval
from morpholander_jax.train.ppo import Carry, Hyper, Trainer


@dataclasses.dataclass(frozen=True)
class Position:
    done: int = 0  # evaluation intervals done
    epochs: int = 0  # epochs done of the next interval
    sums: dict | None = None  # their running metric sums (train/interval.py)


def drive(trainer: Trainer, hyper: Hyper, carry: Carry, stage: int, evals: list[tuple[int, int]], at: Position,
          on_interval: Callable, on_epoch: Callable[[int], None] = lambda stage: None,
          stop: Callable[[], bool] = lambda: False, evaluate: bool = True) -> tuple[Carry, int, Position, float]:
    """Intervals at.done.. of `evals` [(segment, env steps after it)] (train/plan.py eval_steps)
    -> (carry, segment, position, seconds).

    on_interval(segment, index, carry, metrics, seconds) after each whole interval: its index in
    `evals`, its metrics (`means` of its epochs, name -> [K]) and the training seconds it took in
    this call. A stop request (`stop()` before an epoch) returns early: the position is then
    short of the end, with the epochs done of the cut interval and their sums, and `seconds` the
    training seconds of that interval in this call (0.0 when it stopped before any).
    evaluate: compile each segment's evaluation program too."""
    while at.done < len(evals):
        segment = evals[at.done][0]
        if segment != stage:
            stage = segment
            carry = trainer.start(stage, carry.train, hyper)
            trainer.prepare(stage, carry, hyper, evaluate=evaluate)
        if stop():
            return carry, stage, at, 0.0
        carry, sums, epochs, seconds = run_interval(trainer, stage, carry, hyper, lambda: on_epoch(stage),
                                                    start=at.epochs, sums=at.sums, stop=stop)
        if epochs < trainer.stages[stage].epochs_per_eval:
            return carry, stage, Position(at.done, epochs, sums), seconds
        on_interval(stage, at.done, carry, means(sums, epochs), seconds)
        at = Position(at.done + 1)
    return carry, stage, at, 0.0
