"""The landing task: a Brax environment over the team step (system/)."""
from morpholander_jax.envs.config import SCENARIOS, STAGES, EnvConfig, RandomizeConfig, RewardConfig, TaskConfig
from morpholander_jax.envs.landing import ACTION_LAYOUT, OBS_LAYOUT, LandingEnv

__all__ = ["SCENARIOS", "STAGES", "EnvConfig", "RandomizeConfig", "RewardConfig", "TaskConfig", "LandingEnv",
           "OBS_LAYOUT", "ACTION_LAYOUT"]
