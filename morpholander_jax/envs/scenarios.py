"""What each episode of the landing task is: its scenario, its start state, the hover schedule
and the leader's glide (relocated scenario). How an episode ends (the landing rule, the crash
causes) is envs/episode_end.py.

An episode's scenario is an int in the state (`SCENARIO_ID`): a constant for a fixed
`task.scenario`, drawn at reset for `mix`. Each factory branches on the config once, at
construction; the returned functions are pure and jittable.

The start curriculum (`CURRICULUM`: the stage and the start geometry a training curriculum
changes) enters `sample_start` and `hover_schedule` as numbers that may be traced, so one
program serves every stage and every curriculum value; `curriculum_of(task)` gives the config's.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from morpholander_jax.envs.config import MIX, SCENARIOS, EnvConfig
from morpholander_jax.system import Team, TeamState


SCENARIO_ID = {name: i for i, name in enumerate(SCENARIOS)}
EVEN, UNEVEN, RELOCATED = (SCENARIO_ID[n] for n in ("even", "uneven", "relocated"))


# name -> [] float: hold (1.0 while the episode is curriculum stage 1, `hold`), and the task values of that name
CURRICULUM = ("hold", "air_start_fraction", "start_distance", "hold_radius", "layout_yaw_range")


def curriculum_of(task) -> dict[str, float]:
    """The config's start curriculum (TaskConfig): CURRICULUM -> number."""
    return {"hold": float(task.stage == "hold"), "air_start_fraction": task.air_start_fraction,
            "start_distance": task.start_distance, "hold_radius": task.hold_radius,
            "layout_yaw_range": task.layout_yaw_range}


def rough_worlds(cfg: EnvConfig, n_worlds: int) -> np.ndarray:
    """[n_worlds] bool: the worlds that get rough terrain (all for `uneven`, every third for `mix`)."""
    scenario = cfg.task.scenario
    if scenario == MIX:
        return np.arange(n_worlds) % 3 == UNEVEN
    return np.full(n_worlds, scenario == "uneven")


def draw_scenario(cfg: EnvConfig, heights: jax.Array, key: jax.Array) -> jax.Array:
    """[] int32 scenario id of an episode: the configured one, or for `mix` uneven on a rough
    world and on a flat one relocated (odds `task.relocated_share`) or even."""
    scenario = cfg.task.scenario
    if scenario != MIX:
        return jnp.asarray(SCENARIO_ID[scenario], jnp.int32)
    flat = jnp.where(jax.random.bernoulli(key, cfg.task.relocated_share), RELOCATED, EVEN)
    return jnp.where(jnp.any(heights != 0.0), UNEVEN, flat).astype(jnp.int32)


def may_relocate(cfg: EnvConfig) -> bool:
    return cfg.task.scenario in ("relocated", MIX)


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


def yaw_matrix(yaw: jax.Array) -> jax.Array:
    """[3, 3] rotation about the vertical by yaw [] (rad)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pads_at(team: Team, pose: jax.Array) -> jax.Array:
    """World pad centres [2, 3] of a level leader at pose [x, y, z, yaw]."""
    return pose[:3] + pad_offsets(team) @ yaw_matrix(pose[3]).T


def sample_start(cfg: EnvConfig, team: Team, assigned_pad: np.ndarray, key: jax.Array,
                 heights: jax.Array, scenario: jax.Array, now: dict | None = None) -> Start:
    """An episode's start; `now` (CURRICULUM -> [], may be traced; default the config's) sets the
    stage and the start geometry. Both kinds of start are drawn from the same keys and one is
    kept, so a start does not depend on whether the stage is known when tracing."""
    task = cfg.task
    now = curriculum_of(task) if now is None else now
    hold = jnp.asarray(now["hold"]) > 0.5
    F = len(assigned_pad)
    k_leader, k_yaw, k_fol, k_fyaw, k_goal, k_air = jax.random.split(key, 6)
    # The leader and the followers' start line sit either side of the terrain centre, so that both
    # have start_distance / 2 of margin to the terrain edge; the layout turns about that centre by
    # `turn` (its own key, folded in, so that layout_yaw_range 0 draws the same starts as before).
    turn = jnp.asarray(now["layout_yaw_range"], jnp.float32) * jax.random.uniform(
        jax.random.fold_in(key, 7), (), minval=-1.0, maxval=1.0)
    rot = yaw_matrix(turn)
    half = 0.5 * jnp.asarray(now["start_distance"], jnp.float32)
    leader_xy = rot[:2, :2] @ jnp.stack([-half, 0.0]) + _disc(k_leader, task.leader_jitter)
    leader_yaw = turn + jax.random.uniform(k_yaw, (), minval=-task.leader_yaw_range, maxval=task.leader_yaw_range)
    pose = jnp.concatenate([leader_xy, team.standing_height(heights, leader_xy, leader_yaw)[None], leader_yaw[None]])
    landing = pads_at(team, pose)[assigned_pad] + jnp.array([0.0, 0.0, team.hull_half_height])  # [F, 3]
    follower_yaw = jax.random.uniform(k_fyaw, (F,), minval=-math.pi / 6, maxval=math.pi / 6)

    in_air = landing + jnp.array([0.0, 0.0, task.hover_height]) + _ball(k_fol, now["hold_radius"], (F,))
    side = (np.arange(F) % 2 * -2 + 1) * (np.arange(F) // 2 + 0.5) * task.start_separation  # +s/2, -s/2, ...
    nominal = jnp.stack([jnp.full(F, half), jnp.asarray(side, jnp.float32), jnp.zeros(F)], axis=-1)
    jitter = jnp.concatenate([_disc(k_fol, task.start_jitter, (F,)), jnp.zeros((F, 1))], axis=-1)
    on_ground = nominal @ rot.T + jitter
    on_pads = landing + jnp.array([0.0, 0.0, 0.001])  # relocated: carried on the pads
    follower_pos = jnp.where(scenario == RELOCATED, on_pads, on_ground)
    # land stage: a share of even / uneven episodes starts hovering near the pads instead of on the ground
    air = jax.random.bernoulli(k_air, now["air_start_fraction"]) & (scenario != RELOCATED)
    hover = hold | air
    follower_pos = jnp.where(hover, in_air, follower_pos)

    angle = jax.random.uniform(k_goal, (), minval=-math.pi, maxval=math.pi)
    goal_xy = leader_xy + task.relocate_distance * jnp.array([jnp.cos(angle), jnp.sin(angle)])
    goal = jnp.concatenate([goal_xy, team.standing_height(heights, goal_xy, leader_yaw)[None]])
    return Start(follower_pos=follower_pos, follower_yaw=follower_yaw, leader_xy=leader_xy, leader_yaw=leader_yaw,
                 hover=hover, leader_pose=pose, glide_goal=goal)


def hover_schedule(cfg: EnvConfig):
    """(tick, scenario id, hold []) -> [] 1.0 while each follower's target is the hover point
    above its pad (always in the hold stage), else 0.0."""
    task, hz = cfg.task, cfg.system.physics_hz
    if may_relocate(cfg):
        until = round((task.relocate_at + task.relocate_s + task.descend_after) * hz)
        land = lambda tick, scenario: ((tick < until) & (scenario == RELOCATED)).astype(jnp.float32)  # noqa: E731
    else:
        land = lambda tick, scenario: jnp.zeros(())  # noqa: E731
    return lambda tick, scenario, hold: jnp.where(jnp.asarray(hold) > 0.5, 1.0, land(tick, scenario))


def glide_drive(cfg: EnvConfig, team: Team):
    """(state, tick, start [4], goal [3], scenario id) -> state with the leader's base on its
    glide path.

    Relocated episodes only: from relocate_at for relocate_s the base moves on a raised-cosine
    path (zero velocity at both ends), lifted by relocate_lift * sin^2 so the feet clear the
    ground, yaw held; outside that window the leader is left to the physics. A config that never
    relocates gets the identity.
    """
    task, hz = cfg.task, cfg.system.physics_hz
    if not may_relocate(cfg):
        return lambda ts, tick, start, goal, scenario: ts
    a, v = team.index.leader_qpos, team.index.leader_qvel
    T = task.relocate_s

    def drive(ts: TeamState, tick, start, goal, scenario) -> TeamState:
        tau = (tick / hz - task.relocate_at) / T
        active = (tau >= 0.0) & (tau <= 1.0) & (scenario == RELOCATED)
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
