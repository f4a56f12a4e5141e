"""The run's plan: evaluation intervals of equal epochs over the whole run.

An epoch is one call of the compiled training program (`steps_per_epoch` PPO training steps);
an evaluation (and a checkpoint) follows every `epochs_per_eval` epochs. An epoch is one PPO
training step: splitting an interval into epochs changes no arithmetic, and between two epochs
the progress bar moves and a stop request (SIGINT, SIGTERM) takes effect, so a stop comes within
one training step. The device waits for the host about a millisecond per epoch.

The curriculum's stages are no part of the plan: a training step's stage is a traced value of
its env step (train/curriculum.py), so one program trains every stage and members with different
curricula share it. The plan is one segment (`Stage`); the list keeps the drivers' loops general.
"""
from __future__ import annotations

import dataclasses
import math

from morpholander_jax.train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class Stage:
    """A segment of the plan run by one compiled epoch program."""
    name: str
    evals: int  # evaluation intervals in the segment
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
    """num_timesteps split over the num_evals - 1 intervals after the initial evaluation, whole
    training steps each (rounded up)."""
    p = cfg.ppo
    intervals = p.num_evals - 1
    per = max(1, math.ceil(p.num_timesteps / (intervals * p.env_steps_per_training_step)))
    return [Stage("train", intervals, per, 1)]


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
