"""The run's plan: curriculum stages, each a number of evaluation intervals of equal epochs.

An epoch is one call of the compiled training program (`steps_per_epoch` PPO training steps);
an evaluation (and a checkpoint) follows every `epochs_per_eval` epochs. An epoch is one PPO
training step: splitting an interval into epochs changes no arithmetic, and between two epochs
the progress bar moves and a stop request (SIGINT, SIGTERM) takes effect, so a stop comes within
one training step. The device waits for the host about a millisecond per epoch.
"""
from __future__ import annotations

import dataclasses
import math

from morpholander_jax.train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class Stage:
    name: str  # "hold" or "land": the env's task.stage
    evals: int  # evaluation intervals in the stage
    epochs_per_eval: int
    steps_per_epoch: int  # PPO training steps per epoch

    @property
    def epochs(self) -> int:
        return self.evals * self.epochs_per_eval

    @property
    def steps_per_eval(self) -> int:
        return self.epochs_per_eval * self.steps_per_epoch

    def env_steps(self, cfg: TrainConfig) -> int:
        return self.evals * self.steps_per_eval * cfg.ppo.env_steps_per_training_step


def plan(cfg: TrainConfig) -> list[Stage]:
    """Split num_timesteps and the num_evals - 1 intervals after the initial evaluation over the
    curriculum stages (ValueError if a stage would get none)."""
    p = cfg.ppo
    intervals = p.num_evals - 1
    fractions = [("hold", cfg.curriculum.hold_fraction), ("land", 1.0 - cfg.curriculum.hold_fraction)]
    fractions = [(n, f) for n, f in fractions if f > 0]
    if len(fractions) > intervals:
        raise ValueError(f"ppo.num_evals = {p.num_evals} leaves fewer evaluation intervals than curriculum stages")
    counts = [max(1, round(intervals * f)) for _, f in fractions]
    counts[-1] = intervals - sum(counts[:-1])
    stages = []
    for (name, f), n in zip(fractions, counts):
        per = max(1, math.ceil(p.num_timesteps * f / (n * p.env_steps_per_training_step)))
        stages.append(Stage(name, n, per, 1))
    return stages


def total_env_steps(cfg: TrainConfig, stages: list[Stage]) -> int:
    return sum(s.env_steps(cfg) for s in stages)


def eval_steps(cfg: TrainConfig, stages: list[Stage]) -> list[tuple[int, int]]:
    """(stage index, env steps) of every evaluation after the initial one, in order."""
    out, steps = [], 0
    for si, s in enumerate(stages):
        for _ in range(s.evals):
            steps += s.steps_per_eval * cfg.ppo.env_steps_per_training_step
            out.append((si, steps))
    return out
