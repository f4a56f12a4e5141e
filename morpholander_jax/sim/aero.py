"""Aerodynamic effects on the followers, as external wrenches applied inside the jitted step.

Each effect has a scale in `AeroConfig` (0 = off, 1 = the published model); with every scale 0
the team step is built without this module and the dynamics are exactly the base team step's.

- Ground effect, per rotor (gym-pybullet-drones `BaseAviary._groundEffect`, constants from its
  cf2x.urdf: gnd_eff_coeff 11.36859, prop_radius 0.023135 m):
      dT_i = T_i * C * (r / (4 h_i))^2, capped at T_max / 15,
  T_i the rotor's thrust, h_i the rotor's height above the surface right below it: the terrain,
  or a leader pad's top where the rotor is over that pad. gym-pybullet-drones clips h from below
  at h_clip = r / 4 * sqrt(15 T_i C / T_max), which is the same cap. Applied along each rotor's
  axis at the rotor, so an uneven surface under the four rotors also gives a torque.
- Downwash from a follower above onto a follower below (gym-pybullet-drones `_downwash`, cf2x.urdf
  dw_coeff 2267.18, 0.16, -0.11): with dz > 0 the height of the upper drone over the lower one
  and dxy their horizontal distance,
      F_z = -alpha * exp(-dxy^2 / (2 beta^2)), alpha = c1 (r / (4 dz))^2, beta = c2 dz + c3.
  The published model is singular as dz -> 0 (alpha ~ 1 / dz^2: 0.84 N, three times a
  Crazyflie's weight, at dz = 0.3 m; 1.9e4 N at 2 mm, which blows the simulation up when two
  followers sit side by side on the pads). Two additions of ours keep it physical: alpha is
  capped at the upper drone's total rotor thrust (the wash cannot push harder than the momentum
  the rotors put into it), and the force ramps in linearly over 0 < dz < downwash_min_dz
  (drones at nearly equal height are beside each other, not in each other's wash).
- Linear body drag (drone-models cf2x_L250 drag_matrix, diag(-0.0147, -0.0147, -0.0128) N/(m/s)):
  F = R D R^T (v - w), v the follower's velocity and w the wind, both world frame.
- Wind (domain randomization): a constant per world and episode, horizontal, uniform direction,
  speed uniform in [0, wind_speed], plus gusts: a first-order Gauss-Markov process per axis with
  standard deviation gust_std and correlation time gust_tau. Wind acts through the drag term.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from morpholander_jax.config import require


@dataclasses.dataclass(frozen=True)
class AeroConfig:
    ground_effect: float = 0.0  # scale of the ground-effect model (0 off, 1 published)
    downwash: float = 0.0  # scale of the downwash model
    drag: float = 0.0  # scale of the body drag
    wind_speed: float = 0.0  # m/s, maximum of the per-world constant wind
    gust_std: float = 0.0  # m/s, per axis
    gust_tau: float = 1.0  # s
    ground_coeff: float = 11.36859  # gym-pybullet-drones cf2x.urdf gnd_eff_coeff
    prop_radius: float = 0.023135  # m, cf2x.urdf prop_radius
    max_rotor_thrust: float = 0.148  # N, one rotor at PWM 65535 (control/motors.py)
    dw_coeff_1: float = 2267.18  # cf2x.urdf
    dw_coeff_2: float = 0.16
    dw_coeff_3: float = -0.11
    downwash_min_dz: float = 0.05  # m, ramp-in height (ours, see above)
    drag_xy: float = -0.0147  # N/(m/s), drone-models drag_matrix
    drag_z: float = -0.0128

    @property
    def enabled(self) -> bool:
        return self.ground_effect > 0 or self.downwash > 0 or self.drag > 0

    def validate(self):
        for name in ("ground_effect", "downwash", "drag", "wind_speed", "gust_std"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        require(self.gust_tau > 0, "gust_tau", f"must be > 0, got {self.gust_tau}")
        require(self.prop_radius > 0 and self.max_rotor_thrust > 0, "prop_radius", "and max_rotor_thrust must be > 0")
        require(self.downwash_min_dz > 0, "downwash_min_dz", f"must be > 0, got {self.downwash_min_dz}")
        require(self.drag > 0 or (self.wind_speed == 0 and self.gust_std == 0), "wind_speed",
                "wind acts through the drag term: set drag > 0 (e.g. drag=1) or leave wind_speed and gust_std at 0")


@struct.dataclass
class AeroState:
    wind: jax.Array  # [3] m/s, this world's constant wind
    gust: jax.Array  # [3] m/s, current gust
    key: jax.Array  # PRNG key of the gust process


def init_state(cfg: AeroConfig, key: jax.Array) -> AeroState:
    k_dir, k_speed, k_gust, k_next = jax.random.split(key, 4)
    angle = jax.random.uniform(k_dir, (), minval=-math.pi, maxval=math.pi)
    speed = cfg.wind_speed * jax.random.uniform(k_speed, ())
    wind = speed * jnp.array([jnp.cos(angle), jnp.sin(angle), 0.0])
    return AeroState(wind=wind, gust=cfg.gust_std * jax.random.normal(k_gust, (3,)), key=k_next)


def gust_step(cfg: AeroConfig, state: AeroState, dt: float) -> AeroState:
    """Exact discretisation of dg = -g / tau dt + sigma sqrt(2 / tau) dW (stationary std sigma)."""
    key, k = jax.random.split(state.key)
    a = math.exp(-dt / cfg.gust_tau)
    gust = a * state.gust + cfg.gust_std * math.sqrt(1.0 - a * a) * jax.random.normal(k, (3,))
    return state.replace(gust=gust, key=key)


def ground_effect_thrust(cfg: AeroConfig, thrust: jax.Array, height: jax.Array) -> jax.Array:
    """Extra thrust [...] (N) of rotors with thrust [...] (N) at heights [...] (m) above the surface."""
    h = jnp.maximum(height, 1e-4)
    extra = thrust * cfg.ground_coeff * (cfg.prop_radius / (4.0 * h)) ** 2
    return cfg.ground_effect * jnp.minimum(extra, cfg.max_rotor_thrust / 15.0)


def downwash_force(cfg: AeroConfig, pos: jax.Array, thrust: jax.Array) -> jax.Array:
    """World force [F, 3] on each follower from the followers above it; pos [F, 3], thrust [F]
    each follower's total rotor thrust (N)."""
    dz = pos[None, :, 2] - pos[:, None, 2]  # [i, j]: height of j above i
    dxy = jnp.linalg.norm(pos[None, :, :2] - pos[:, None, :2] + 1e-12, axis=-1)
    above = dz > 0.0
    dz = jnp.where(above, dz, 1.0)
    alpha = jnp.minimum(cfg.dw_coeff_1 * (cfg.prop_radius / (4.0 * dz)) ** 2, thrust[None, :])
    beta = cfg.dw_coeff_2 * dz + cfg.dw_coeff_3
    ramp = jnp.clip(dz / cfg.downwash_min_dz, 0.0, 1.0)
    fz = jnp.where(above, -ramp * alpha * jnp.exp(-0.5 * dxy ** 2 / (beta ** 2 + 1e-12)), 0.0)
    return cfg.downwash * jnp.stack([jnp.zeros_like(fz[:, 0]), jnp.zeros_like(fz[:, 0]), fz.sum(axis=1)], -1)


def drag_force(cfg: AeroConfig, rot: jax.Array, vel: jax.Array, air: jax.Array) -> jax.Array:
    """World force [F, 3]; rot [F, 3, 3] body-to-world, vel [F, 3], air [3] wind velocity."""
    d = jnp.array([cfg.drag_xy, cfg.drag_xy, cfg.drag_z])
    v_body = jnp.einsum("fji,fj->fi", rot, vel - air)
    return cfg.drag * jnp.einsum("fij,fj->fi", rot, d * v_body)
