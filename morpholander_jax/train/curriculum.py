"""The start curriculum over a run: each training step's stage and start geometry.

A member's curriculum is a few numbers (`values(cfg)`: [] each, [K] stacked in train/ppo.py's
`Hyper`), and `now(values, env_steps)` is the env's start curriculum (envs/scenarios.py
CURRICULUM) for a training step that starts at `env_steps`. It is pure and traced, so members
with different curricula share one program, and it needs only the learner's env step counter,
which the state carries (a resume needs nothing more), as `ppo.learning_rate_schedule=linear`.

- Stage: `hold` while a training step starts before `hold_steps` (curriculum.hold_fraction of
  the plan's training steps, rounded to whole steps), then `land`. An episode keeps the stage
  it was reset in to its end, so the worlds go on across the boundary.
- Growth: over the land stage, env.task.air_start_fraction and env.task.start_distance move
  linearly from their configured values (at its start) by curriculum.*_change (at its end).
- An evaluation after the step that ended at `env_steps` is in that step's stage and geometry
  (`evaluated`); the first, at step 0, in the first step's. It never starts in the air, and
  its layout is the paper's (env.task.layout_yaw_range is a training randomization).
"""
from __future__ import annotations

import jax.numpy as jnp

from morpholander_jax.envs.config import STAGES
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.plan import plan, total_env_steps

KEYS = ("hold_steps", "total_steps", "air_start_fraction", "air_start_fraction_change", "start_distance",
        "start_distance_change", "hold_radius", "layout_yaw_range")


def hold_steps(cfg: TrainConfig) -> int:
    """Env steps of the hold stage: hold_fraction of the plan's training steps, whole steps."""
    n = cfg.ppo.env_steps_per_training_step
    return round(cfg.curriculum.hold_fraction * total_env_steps(cfg, plan(cfg)) / n) * n


def values(cfg: TrainConfig) -> dict[str, float]:
    """The member's curriculum numbers (KEYS)."""
    task, c = cfg.env.task, cfg.curriculum
    return {"hold_steps": float(hold_steps(cfg)), "total_steps": float(total_env_steps(cfg, plan(cfg))),
            "air_start_fraction": task.air_start_fraction, "air_start_fraction_change": c.air_start_fraction_change,
            "start_distance": task.start_distance, "start_distance_change": c.start_distance_change,
            "hold_radius": task.hold_radius, "layout_yaw_range": task.layout_yaw_range}


def now(v: dict, env_steps) -> dict:
    """The start curriculum (scenarios.CURRICULUM -> [] float32) of a training step starting at
    `env_steps` ([] number): v from `values`, [] each (may be traced)."""
    e = jnp.asarray(env_steps, jnp.float32)
    land = jnp.clip((e - v["hold_steps"]) / jnp.maximum(v["total_steps"] - v["hold_steps"], 1.0), 0.0, 1.0)
    return {"hold": (e < v["hold_steps"]).astype(jnp.float32),
            "air_start_fraction": v["air_start_fraction"] + v["air_start_fraction_change"] * land,
            "start_distance": v["start_distance"] + v["start_distance_change"] * land,
            "hold_radius": jnp.asarray(v["hold_radius"], jnp.float32),
            "layout_yaw_range": jnp.asarray(v["layout_yaw_range"], jnp.float32)}


def evaluated(v: dict, env_steps, per_step: int) -> dict:
    """`now` for an evaluation of the learner at `env_steps`, per_step env steps per training
    step: the last step's stage and geometry, no air starts, the paper's layout (not turned)."""
    e = jnp.maximum(jnp.asarray(env_steps, jnp.float32) - per_step, 0.0)
    zero = jnp.zeros((), jnp.float32)
    return dict(now(v, e), air_start_fraction=zero, layout_yaw_range=zero)


def stage_at(cfg: TrainConfig, env_steps: int) -> int:
    """The stage (index into STAGES) of the learner at `env_steps`, as `evaluated` has it."""
    last = max(env_steps - cfg.ppo.env_steps_per_training_step, 0)
    return STAGES.index("hold" if last < hold_steps(cfg) else "land")
