"""Sizes and placements the team reads off the scene: the follower hull, the leader's pads and
base box, its shoulders, and where a level leader's feet stand on the terrain."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from morpholander_jax.sim import terrain
from morpholander_jax.sim.scene import SceneIndex


class Geometry:
    """Team's geometry part: hull, pad and base sizes, shoulder positions, foot placement."""

    def _init_geometry(self, mj: mujoco.MjModel, ix: SceneIndex):
        self.hull_half_height = float(mj.geom_size[ix.follower_geom[0], 2])
        # Horizontal radius that bounds a follower's geoms (the rotor discs' tips): each geom's
        # bounding sphere (geom_rbound) around its offset from the body centre.
        body = mj.geom_bodyid[ix.follower_geom[0]]
        own = mj.geom_bodyid == body
        self.hull_radius = float(np.max(np.linalg.norm(mj.geom_pos[own, :2], axis=-1) + mj.geom_rbound[own]))
        # Base-frame shoulder positions [4, 3] and radial directions [4, 2], for foot placement.
        self._shoulder = np.array(self.legs.shoulder_pos)
        self._radial = np.stack([np.cos(self.legs.leg_yaw), np.sin(self.legs.leg_yaw)], axis=-1)
        self.pad_half_box = np.array(mj.geom_size[ix.pad_geom])  # [2, 3] the pad boxes
        self.pad_half_size = self.pad_half_box[:, :2]  # [2, 2] x, y half widths
        self.base_half_size = np.array(mj.geom_size[ix.base_geom])  # [3] the leader base box

    def foot_xy(self, leader_xy: jax.Array, leader_yaw: jax.Array) -> jax.Array:
        """World xy [4, 2] of the feet at x = 0 for a level leader at `leader_xy`, `leader_yaw`."""
        reach = self._shoulder[:, :2] + self.cfg.levelling.foot_offset * self._radial
        c, s = jnp.cos(leader_yaw), jnp.sin(leader_yaw)
        rot = jnp.array([[c, -s], [s, c]])
        return leader_xy + reach @ rot.T

    def standing_height(self, heights: jax.Array, leader_xy: jax.Array, leader_yaw: jax.Array,
                        drop: float = 0.005) -> jax.Array:
        """Base height [] of a level leader at x = 0 whose highest foot is `drop` above the ground."""
        sx, sy, _, _ = self.hfield_size
        ground = terrain.height_at(heights, self.foot_xy(leader_xy, leader_yaw), sx, sy)
        foot_z = self._shoulder[0, 2] - self.cfg.levelling.stance_depth - self.legs.foot_radius
        return jnp.max(ground) - foot_z + drop
