"""`SystemConfig`: the team step's rates, solver and contact budget, and its parts' configs
(follower cascade, leader levelling, terrain, aerodynamics)."""
from __future__ import annotations

import dataclasses

import mujoco

from morpholander_jax.config import ConfigError, require
from morpholander_jax.control import CascadeConfig
from morpholander_jax.leader.levelling import LevellingConfig
from morpholander_jax.sim.aero import AeroConfig
from morpholander_jax.sim.terrain import TerrainConfig

# Contacts kept per body resting on the ground (leader, each follower) by max_contacts = -1: with
# every body at rest on rough terrain at most 17 of the two-follower scene's 72 penetrate.
CONTACTS_PER_GROUNDED_BODY = 8
CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


@dataclasses.dataclass(frozen=True)
class SystemConfig:
    n_followers: int = 2
    physics_hz: int = 500  # the rate of every part: mjx.step, the PID cascade, Algorithm 1's sampling
    solver_iterations: int = 4
    ls_iterations: int = 8
    cone: str = "pyramidal"  # friction cone: "pyramidal" (4 rows a contact) or "elliptic" (3)
    # MJX keeps the deepest this many contacts a tick; 0: all it allocates (72 with 2 followers);
    # -1: CONTACTS_PER_GROUNDED_BODY per body on the ground (docs/performance.md)
    max_contacts: int = -1
    cascade: CascadeConfig = CascadeConfig()
    levelling: LevellingConfig = LevellingConfig()
    terrain: TerrainConfig = TerrainConfig()
    aero: AeroConfig = AeroConfig()

    def validate(self):
        require(self.n_followers >= 1, "n_followers", f"must be >= 1, got {self.n_followers}")
        require(self.physics_hz > 0, "physics_hz", f"must be > 0, got {self.physics_hz}")
        require(self.solver_iterations >= 1, "solver_iterations", "must be >= 1")
        require(self.ls_iterations >= 1, "ls_iterations", "must be >= 1")
        require(self.cone in CONES, "cone", f"must be one of {sorted(CONES)}, got {self.cone!r}")
        require(self.max_contacts >= -1, "max_contacts", f"must be >= -1 (-1: auto, 0: all), got {self.max_contacts}")
        for name, check in (("levelling", self.levelling.sample_ticks), ("cascade", self.cascade.check_rate)):
            try:
                check(self.physics_hz)
            except ConfigError as exc:
                raise ConfigError(f"{name}.{exc}") from None

    @property
    def contact_limit(self) -> int:
        """Contacts MJX keeps a tick (0: all)."""
        if self.max_contacts == -1:
            return CONTACTS_PER_GROUNDED_BODY * (self.n_followers + 1)
        return self.max_contacts
