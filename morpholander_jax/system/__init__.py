"""System layer: the team step (follower PID cascades + leader levelling + MJX physics).

Layer order: sim <- control, leader <- system <- envs <- train/evaluate/export/sweep <- cli.
"""
from morpholander_jax.system.config import SystemConfig
from morpholander_jax.system.sensors import FollowerSensors, quat_tilt
from morpholander_jax.system.team import Team, TeamState

__all__ = ["SystemConfig", "Team", "TeamState", "FollowerSensors", "quat_tilt"]
