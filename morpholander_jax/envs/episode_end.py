"""How an episode of the landing task ends: the landing rule (shared with the evaluation's
metrics) and the crash causes, each a pure function of one world's state.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.sim import terrain
from morpholander_jax.system import Team, quat_tilt


def resting(horiz, dz, speed, hover, pad_half: float, land_height: float, land_speed: float):
    """The landing rule, for jnp or numpy arrays of one shape (the env and the evaluation
    metrics share it): resting on the assigned pad, i.e. horizontally within its half width,
    within land_height (task.land_height) of the resting height, slower than land_speed, while
    the task no longer asks for a hover. A follower has landed once it rests for
    task.land_hold_s (training) or the protocol's rest_s (evaluation)."""
    return (horiz < pad_half) & (abs(dz) < land_height) & (speed < land_speed) & (hover < 0.5)


def collided(team: Team, pos: jax.Array) -> jax.Array:
    """[] bool: two followers' hulls overlap. Each hull is the upright cylinder that bounds the
    drone (radius team.hull_radius, the rotor tips; half height team.hull_half_height); two
    overlap when their centres are closer than two radii horizontally and two half heights
    vertically. pos [F, 3]."""
    F = pos.shape[0]
    if F < 2:
        return jnp.zeros((), bool)
    i, j = np.triu_indices(F, k=1)
    d = pos[i] - pos[j]
    near = (jnp.linalg.norm(d[:, :2], axis=-1) < 2 * team.hull_radius) & (jnp.abs(d[:, 2]) < 2 * team.hull_half_height)
    return jnp.any(near)


def _local(data, geom: int, pos: jax.Array) -> jax.Array:
    """[F, 3]: pos [F, 3] in the frame of geom `geom`."""
    return (pos - data.geom_xpos[geom]) @ data.geom_xmat[geom]


def _in_box(data, geom: int, half: np.ndarray, pos: jax.Array, grow: np.ndarray) -> jax.Array:
    """[F] bool: pos [F, 3] inside box geom `geom` (half sizes [3]) grown by `grow` [3]."""
    return jnp.all(jnp.abs(_local(data, geom, pos)) < half + grow, axis=-1)


def under_leader(team: Team, data, pos: jax.Array) -> jax.Array:
    """[F] bool: the follower's centre is below the leader's base, within the base's footprint
    grown by the hull radius: where the legs are. pos [F, 3]."""
    local = _local(data, team.index.base_geom, pos)
    half = team.base_half_size
    inside = jnp.all(jnp.abs(local[:, :2]) < half[:2] + team.hull_radius, axis=-1)
    return inside & (local[:, 2] < -half[2])


def touching_leader(team: Team, data, pos: jax.Array) -> jax.Array:
    """[F] bool: the follower's hull (radius hull_radius, half height hull_half_height) is within
    5 mm of the leader's base or a pad (boxes). pos [F, 3]."""
    ix = team.index
    grow = np.array([team.hull_radius, team.hull_radius, team.hull_half_height + 0.005])
    boxes = [(ix.base_geom, team.base_half_size)] + [(g, team.pad_half_box[i]) for i, g in enumerate(ix.pad_geom)]
    return jnp.any(jnp.stack([_in_box(data, g, half, pos, grow) for g, half in boxes]), axis=0)


CRASH_CAUSES = ("terrain", "leader", "legs", "tilt", "bounds", "collision")


def crash_causes(cfg: EnvConfig, team: Team, data, sensors, heights) -> dict[str, jax.Array]:
    """CRASH_CAUSES -> [] bool, the ways an episode ends in a crash: some follower met the
    terrain faster than crash_speed, met the leader's base or pads faster than crash_speed, flew
    under the leader's base (into its legs), flipped past crash_tilt, left the bounds; or two
    followers collided."""
    task = cfg.task
    sx, sy, _, _ = team.hfield_size
    pos, vel = sensors.pos, sensors.vel
    clearance = pos[:, 2] - terrain.height_at(heights, pos[:, :2], sx, sy) - team.hull_half_height
    fast = jnp.linalg.norm(vel, axis=-1) > task.crash_speed
    out = (jnp.max(jnp.abs(pos[:, :2]), axis=-1) > task.bounds_xy) | (pos[:, 2] > task.bounds_z)
    return {"terrain": jnp.any((clearance < 0.005) & fast),
            "leader": jnp.any(touching_leader(team, data, pos) & fast),
            "legs": jnp.any(under_leader(team, data, pos)),
            "tilt": jnp.any(quat_tilt(sensors.quat) > task.crash_tilt),
            "bounds": jnp.any(out),
            "collision": collided(team, pos)}
