"""Kinematics of one 3-DoF MorphoGear leg, in its vertical radial plane.

Leg frame: origin at the shoulder axis, u outward along the leg's radial direction, w up. The
shoulder and knee axes are tangential (u x w), so a positive angle lifts the distal link; the hip
(abduction about u) stays at 0 while levelling, which keeps the foot in the radial plane. With
the thigh of length L1 and the shin (to the foot centre) of length L2:

    knee = L1 (cos q1, sin q1),   foot = knee + L2 (cos(q1 + q2), sin(q1 + q2)).

The IK picks the knee-up branch (q2 < 0: thigh above the shoulder-foot line), as on the robot.
"""
from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np

from morpholander_jax.sim.scene import SceneIndex


@dataclasses.dataclass(frozen=True)
class LegGeometry:
    """Link lengths and shoulder placement read from the compiled model (metres, radians)."""

    thigh: float  # L1: shoulder axis to knee axis
    shin: float  # L2: knee axis to foot centre
    foot_radius: float
    shoulder_pos: tuple[tuple[float, float, float], ...]  # [4] in the base frame
    leg_yaw: tuple[float, ...]  # [4] direction of each leg's radial axis in the base frame

    @classmethod
    def from_model(cls, model: mujoco.MjModel, index: SceneIndex) -> "LegGeometry":
        thigh = index.leg_body
        knee_body = np.array([model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"leader/leg{k}_knee")]
                              for k in range(len(thigh))])
        lengths = model.body_pos[knee_body, 0]
        shins = model.site_pos[index.foot_site, 0]
        if not (np.allclose(lengths, lengths[0]) and np.allclose(shins, shins[0])):
            raise ValueError("legs of the leader model are not identical")
        yaw = [float(np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2)))
               for q in model.body_quat[thigh]]
        return cls(
            thigh=float(lengths[0]),
            shin=float(shins[0]),
            foot_radius=float(model.geom_size[index.foot_geom[0], 0]),
            shoulder_pos=tuple(tuple(float(v) for v in p) for p in model.body_pos[thigh]),
            leg_yaw=tuple(yaw),
        )


def leg_fk(geom: LegGeometry, q_shoulder, q_knee):
    """Foot centre (u, w) in the leg frame for joint angles [...]."""
    knee_u, knee_w = geom.thigh * jnp.cos(q_shoulder), geom.thigh * jnp.sin(q_shoulder)
    a = q_shoulder + q_knee
    return knee_u + geom.shin * jnp.cos(a), knee_w + geom.shin * jnp.sin(a)


def leg_ik(geom: LegGeometry, u, w):
    """Shoulder and knee angles [...] that put the foot centre at (u, w); reach is clamped."""
    l1, l2 = geom.thigh, geom.shin
    d2 = u**2 + w**2
    c2 = jnp.clip((d2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    q_knee = -jnp.arccos(c2)
    q_shoulder = jnp.arctan2(w, u) - jnp.arctan2(l2 * jnp.sin(q_knee), l1 + l2 * jnp.cos(q_knee))
    return q_shoulder, q_knee
