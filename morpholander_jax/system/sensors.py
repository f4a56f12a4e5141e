"""What the team senses from an MJX state: each follower's true pose, velocity and gyro, the
leader's attitude and the pad centres; and the tilt of an attitude."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from morpholander_jax.sim.scene import SceneIndex


@struct.dataclass
class FollowerSensors:
    pos: jax.Array  # [F, 3] world
    quat: jax.Array  # [F, 4] wxyz
    vel: jax.Array  # [F, 3] world
    gyro: jax.Array  # [F, 3] body rad/s


def quat_tilt(quat: jax.Array) -> jax.Array:
    """Angle [rad] between a body's z axis and world z, for quaternions [..., 4] (wxyz)."""
    zz = 1.0 - 2.0 * (quat[..., 1] ** 2 + quat[..., 2] ** 2)
    return jnp.arccos(jnp.clip(zz, -1.0, 1.0))


class Sensing:
    """Team's sensing part: the followers' qpos and qvel addresses [F, k], and the reads."""

    def _init_sensing(self, ix: SceneIndex):
        f = np.arange(3)
        self._fpos = ix.follower_qpos[:, None] + f
        self._fquat = ix.follower_qpos[:, None] + 3 + np.arange(4)
        self._fvel = ix.follower_qvel[:, None] + f
        self._fgyro = ix.follower_qvel[:, None] + 3 + f

    def sensors(self, data: mjx.Data) -> FollowerSensors:
        return FollowerSensors(pos=data.qpos[self._fpos], quat=data.qpos[self._fquat],
                               vel=data.qvel[self._fvel], gyro=data.qvel[self._fgyro])

    def leader_quat(self, data: mjx.Data) -> jax.Array:
        a = self.index.leader_qpos
        return data.qpos[a + 3:a + 7]

    def pad_pos(self, data: mjx.Data) -> jax.Array:
        """Pad centres [2, 3] (top surface) in the world."""
        return data.site_xpos[self.index.pad_site]
