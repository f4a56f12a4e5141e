"""Scenario pieces of the landing task: start states, the hover schedule, the leader's glide
(relocated scenario) and crash detection. Each factory branches on the config once, at
construction; the returned functions are pure and jittable.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.sim import terrain
from morpholander_jax.system import Team
from morpholander_jax.system.team import TeamState, quat_tilt


@struct.dataclass
class Start:
    follower_pos: jax.Array  # [F, 3] (z below resting height means "on the ground")
    follower_yaw: jax.Array  # [F]
    leader_xy: jax.Array  # [2]
    leader_yaw: jax.Array  # []
    hover: jax.Array  # [] bool: followers start hovering
    leader_pose: jax.Array  # [4] x, y, base z, yaw at reset
    glide_goal: jax.Array  # [3] x, y, base z where the relocated leader halts


def _disc(key, radius, shape=()) -> jax.Array:
    """Uniform points [..., 2] in a disc."""
    k1, k2 = jax.random.split(key)
    r = radius * jnp.sqrt(jax.random.uniform(k1, shape))
    a = jax.random.uniform(k2, shape, minval=-math.pi, maxval=math.pi)
    return jnp.stack([r * jnp.cos(a), r * jnp.sin(a)], axis=-1)


def _ball(key, radius, shape=()) -> jax.Array:
    """Uniform points [..., 3] in a ball."""
    k1, k2 = jax.random.split(key)
    d = jax.random.normal(k1, shape + (3,))
    d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    return radius * jax.random.uniform(k2, shape + (1,)) ** (1 / 3) * d


def pad_offsets(team: Team) -> np.ndarray:
    """Pad centres [2, 3] in the leader's base frame (from the model's site positions)."""
    mj, ix = team.mj_model, team.index
    assert np.all(mj.site_bodyid[ix.pad_site] == ix.leader_body), "pad sites must sit on the leader base"
    return np.array(mj.site_pos[ix.pad_site])


def pads_at(team: Team, pose: jax.Array) -> jax.Array:
    """World pad centres [2, 3] of a level leader at pose [x, y, z, yaw]."""
    c, s = jnp.cos(pose[3]), jnp.sin(pose[3])
    rot = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return pose[:3] + pad_offsets(team) @ rot.T


def sample_start(cfg: EnvConfig, team: Team, assigned_pad: np.ndarray, key: jax.Array,
                 heights: jax.Array) -> Start:
    task = cfg.task
    F = len(assigned_pad)
    k_leader, k_yaw, k_fol, k_fyaw, k_goal = jax.random.split(key, 5)
    # The leader and the followers' start line sit either side of the terrain centre, so that both
    # have start_distance / 2 of margin to the terrain edge.
    leader_xy = jnp.array([-0.5 * task.start_distance, 0.0]) + _disc(k_leader, task.leader_jitter)
    leader_yaw = jax.random.uniform(k_yaw, (), minval=-task.leader_yaw_range, maxval=task.leader_yaw_range)
    pose = jnp.concatenate([leader_xy, team.standing_height(heights, leader_xy, leader_yaw)[None], leader_yaw[None]])
    landing = pads_at(team, pose)[assigned_pad] + jnp.array([0.0, 0.0, team.hull_half_height])  # [F, 3]
    follower_yaw = jax.random.uniform(k_fyaw, (F,), minval=-math.pi / 6, maxval=math.pi / 6)

    if task.stage == "hold":
        follower_pos = landing + jnp.array([0.0, 0.0, task.hover_height]) + _ball(k_fol, task.hold_radius, (F,))
        hover = jnp.array(True)
    elif task.scenario == "relocated":
        follower_pos = landing + jnp.array([0.0, 0.0, 0.001])
        hover = jnp.array(False)
    else:
        side = (np.arange(F) % 2 * -2 + 1) * (np.arange(F) // 2 + 0.5) * task.start_separation  # +s/2, -s/2, ...
        nominal = np.stack([np.full(F, 0.5 * task.start_distance), side, np.zeros(F)], axis=-1)
        jitter = jnp.concatenate([_disc(k_fol, task.start_jitter, (F,)), jnp.zeros((F, 1))], axis=-1)
        follower_pos = jnp.asarray(nominal) + jitter
        hover = jnp.array(False)

    angle = jax.random.uniform(k_goal, (), minval=-math.pi, maxval=math.pi)
    goal_xy = leader_xy + task.relocate_distance * jnp.array([jnp.cos(angle), jnp.sin(angle)])
    goal = jnp.concatenate([goal_xy, team.standing_height(heights, goal_xy, leader_yaw)[None]])
    return Start(follower_pos=follower_pos, follower_yaw=follower_yaw, leader_xy=leader_xy, leader_yaw=leader_yaw,
                 hover=hover, leader_pose=pose, glide_goal=goal)


def hover_schedule(cfg: EnvConfig):
    """tick -> 1.0 while each follower's target is the hover point above its pad, else 0.0."""
    task, hz = cfg.task, cfg.system.physics_hz
    if task.stage == "hold":
        return lambda tick: jnp.ones(())
    if task.scenario == "relocated":
        until = round((task.relocate_at + task.relocate_s + task.descend_after) * hz)
        return lambda tick: (tick < until).astype(jnp.float32)
    return lambda tick: jnp.zeros(())


def glide_drive(cfg: EnvConfig, team: Team):
    """(state, tick, start [4], goal [3]) -> state with the leader's base on its glide path.

    Relocated scenario only: from relocate_at for relocate_s the base moves on a raised-cosine
    path (zero velocity at both ends), lifted by relocate_lift * sin^2 so the feet clear the
    ground, yaw held; outside that window the leader is left to the physics. Other scenarios get
    the identity.
    """
    task, hz = cfg.task, cfg.system.physics_hz
    if task.scenario != "relocated":
        return lambda ts, tick, start, goal: ts
    a, v = team.index.leader_qpos, team.index.leader_qvel
    T = task.relocate_s

    def drive(ts: TeamState, tick, start, goal) -> TeamState:
        tau = (tick / hz - task.relocate_at) / T
        active = (tau >= 0.0) & (tau <= 1.0)
        tau = jnp.clip(tau, 0.0, 1.0)
        s = 0.5 * (1.0 - jnp.cos(math.pi * tau))
        ds = 0.5 * math.pi / T * jnp.sin(math.pi * tau)
        delta = goal - start[:3]
        up = jnp.array([0.0, 0.0, 1.0])
        pos = start[:3] + delta * s + up * task.relocate_lift * jnp.sin(math.pi * tau) ** 2
        vel = delta * ds + up * task.relocate_lift * math.pi / T * jnp.sin(2 * math.pi * tau)
        quat = jnp.array([jnp.cos(start[3] / 2), 0.0, 0.0, jnp.sin(start[3] / 2)])
        d = ts.data
        qpos = jnp.where(active, d.qpos.at[a:a + 3].set(pos).at[a + 3:a + 7].set(quat), d.qpos)
        qvel = jnp.where(active, d.qvel.at[v:v + 6].set(jnp.concatenate([vel, jnp.zeros(3)])), d.qvel)
        return ts.replace(data=d.replace(qpos=qpos, qvel=qvel))

    return drive


def crashed(cfg: EnvConfig, team: Team, data, sensors, heights) -> jax.Array:
    """[] bool: some follower flipped past crash_tilt, left the bounds, or met the terrain faster
    than crash_speed."""
    task = cfg.task
    sx, sy, _, _ = team.hfield_size
    pos, vel = sensors.pos, sensors.vel
    clearance = pos[:, 2] - terrain.height_at(heights, pos[:, :2], sx, sy) - team.hull_half_height
    hit = (clearance < 0.005) & (jnp.linalg.norm(vel, axis=-1) > task.crash_speed)
    flipped = quat_tilt(sensors.quat) > task.crash_tilt
    out = (jnp.max(jnp.abs(pos[:, :2]), axis=-1) > task.bounds_xy) | (pos[:, 2] > task.bounds_z)
    return jnp.any(hit | flipped | out)
