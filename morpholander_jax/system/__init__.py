"""System layer: the team step (follower PID cascades + leader levelling + MJX physics).

Layer order: sim <- control, leader <- system <- envs <- train/evaluate/export/sweep <- cli.
"""
from morpholander_jax.system.team import SystemConfig, Team, TeamState

__all__ = ["SystemConfig", "Team", "TeamState"]
