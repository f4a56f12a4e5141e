"""Leader layer: leg kinematics and the paper's load-feedback levelling (Algorithm 1)."""
from morpholander_jax.leader.kinematics import LegGeometry, leg_fk, leg_ik
from morpholander_jax.leader.levelling import LevellingConfig, LevellingState, init_levelling, levelling_step, shoulder_load

__all__ = ["LegGeometry", "leg_fk", "leg_ik", "LevellingConfig", "LevellingState", "init_levelling",
           "levelling_step", "shoulder_load"]
