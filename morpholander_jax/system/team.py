"""The MorphoLander team as one pure, jittable, vmappable step at the physics rate.

`Team(cfg)` loads the scene once, looks every index up by name, and composes the step from the
configuration; `step(model, state, vel_sp)` then runs, for one world,

  1. the Crazyflie PID cascade of every follower (vmapped over followers) on its true state,
     writing the rotor thrust commands (the rotor lag is the actuators' filter dynamics),
  2. Algorithm 1 on the leader's shoulder loads and the leg IK, writing the servo targets,
  3. one `mjx.step`.

The model is an argument so that per-world models (own terrain, masses, motor lag) batch with
`jax.vmap(step, in_axes=(model_axes, 0, 0))`.

`Team` keeps the scene, the reset and the step; its other parts come one a module: the terrain
in the model (hfield.py), the sizes read off the scene (geometry.py), the sensor reads
(sensors.py) and the aerodynamic forces (aero_forces.py). Its configuration is config.py's.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from morpholander_jax.config import validate
from morpholander_jax.control import CascadeState, cascade_step, hover_pwm, init_state, vz_integ_for_pwm
from morpholander_jax.leader.kinematics import LegGeometry
from morpholander_jax.leader.levelling import LevellingState, init_levelling, leg_targets, levelling_step, shoulder_load
from morpholander_jax.sim import aero, scene, terrain
from morpholander_jax.sim.aero import AeroState
from morpholander_jax.system.aero_forces import AeroForces
from morpholander_jax.system.config import CONES, SystemConfig
from morpholander_jax.system.geometry import Geometry
from morpholander_jax.system.hfield import HeightField
from morpholander_jax.system.sensors import Sensing, quat_tilt

GRAVITY = 9.81


def positions_and_actuation(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """What a state at rest needs before its first tick: body, site and geom poses (the
    observation and the pads) and the actuator forces (the leader's servo loads), without
    collision and the constraint solve of `mjx.forward`. `mjx.step` recomputes every derived
    quantity from qpos, qvel, act and ctrl, so the first tick is the same; the reset compiles
    and runs at a fraction of a forward pass."""
    data = mjx.kinematics(model, data)
    data = mjx.com_pos(model, data)
    data = mjx.transmission(model, data)
    data = mjx.fwd_velocity(model, data)
    return mjx.fwd_actuation(model, data)


@struct.dataclass
class TeamState:
    data: mjx.Data
    cascade: CascadeState  # leaves [F, ...]
    level: LevellingState
    aero: AeroState  # wind and gust of this world (unused while system.aero is off)


class Team(HeightField, Geometry, Sensing, AeroForces):
    """Scene, indices and the composed step for one configuration."""

    def __init__(self, cfg: SystemConfig = SystemConfig()):
        validate(cfg)
        self.cfg = cfg
        mj = scene.load_model(cfg.n_followers, cfg.contact_limit)
        mj.opt.timestep = 1.0 / cfg.physics_hz
        mj.opt.iterations = cfg.solver_iterations
        mj.opt.ls_iterations = cfg.ls_iterations
        mj.opt.cone = CONES[cfg.cone]
        self.mj_model = mj
        self.index = ix = scene.SceneIndex.from_model(mj)
        self.legs = LegGeometry.from_model(mj, ix)
        self.mjx_model = mjx.put_model(mj)
        self.stall_torque = jnp.asarray(mj.actuator_forcerange[ix.leg_act[:, 0], 1])
        self.follower_actadr = jnp.asarray(mj.actuator_actadr[ix.follower_act])
        self._init_hfield(mj, ix.hfield)
        self._init_geometry(mj, ix)
        self._init_sensing(ix)
        self._external = self._aero_step() if cfg.aero.enabled else None

    # --- reset -------------------------------------------------------------------------------
    def init(self, model: mjx.Model, heights: jax.Array, follower_pos: jax.Array,
             leader_xy: jax.Array = jnp.zeros(2), leader_yaw: jax.Array = jnp.zeros(()),
             follower_yaw: jax.Array | None = None, hover: jax.Array = jnp.zeros((), bool),
             drop: float = 0.005, key: jax.Array | None = None) -> TeamState:
        """A state at rest: leader level with its highest foot `drop` above the ground, legs at x = 0.

        follower_pos [F, 3]: world positions; a z below the hull's resting height is lifted to rest
        on the terrain. `hover` (bool, may be traced) starts the followers hovering: rotor thrust at
        weight/4 and the vz integrator warm-started at hover PWM, as after a settled take-off.
        `key` draws the world's wind and gust (system.aero); None uses PRNGKey(0).
        """
        ix, cfg = self.index, self.cfg
        F = ix.n_followers
        sx, sy, _, _ = self.hfield_size
        follower_yaw = jnp.zeros(F) if follower_yaw is None else follower_yaw
        lev = init_levelling(cfg.levelling)
        targets = leg_targets(cfg.levelling, self.legs, lev.x)  # [4, 3]
        base_z = self.standing_height(heights, leader_xy, leader_yaw, drop)
        qpos = jnp.asarray(self.mj_model.qpos0)
        a = ix.leader_qpos
        qpos = qpos.at[a:a + 3].set(jnp.array([leader_xy[0], leader_xy[1], base_z]))
        qpos = qpos.at[a + 3:a + 7].set(jnp.array([jnp.cos(leader_yaw / 2), 0.0, 0.0, jnp.sin(leader_yaw / 2)]))
        qpos = qpos.at[ix.leg_qpos].set(targets)
        rest = terrain.height_at(heights, follower_pos[:, :2], sx, sy) + self.hull_half_height + 0.001
        fpos = follower_pos.at[:, 2].set(jnp.maximum(follower_pos[:, 2], rest))
        qpos = qpos.at[self._fpos].set(fpos)
        fquat = jnp.stack([jnp.cos(follower_yaw / 2), 0 * follower_yaw, 0 * follower_yaw, jnp.sin(follower_yaw / 2)], -1)
        qpos = qpos.at[self._fquat].set(fquat)

        mass = model.body_mass[ix.follower_body]  # [F]
        c = cfg.cascade
        vz_integ = jnp.where(hover, vz_integ_for_pwm(c, hover_pwm(mass, GRAVITY, c.motors)), 0.0)
        cascade = jax.vmap(lambda yaw, vi, q: init_state(c, yaw_deg=yaw, vz_integ=vi, quat_wxyz=q))(
            jnp.rad2deg(follower_yaw), vz_integ, fquat)

        data = mjx.make_data(model)
        act = data.act.at[self.follower_actadr].set(jnp.where(hover, mass[:, None] * GRAVITY / 4.0, 0.0))
        ctrl = data.ctrl.at[ix.leg_act].set(targets)
        data = data.replace(qpos=qpos, act=act, ctrl=ctrl)
        data = positions_and_actuation(model, data)
        wind = aero.init_state(cfg.aero, jax.random.PRNGKey(0) if key is None else key)
        return TeamState(data=data, cascade=cascade, level=lev, aero=wind)

    # --- step --------------------------------------------------------------------------------
    def step(self, model: mjx.Model, state: TeamState, vel_sp: jax.Array, armed: jax.Array | None = None) -> TeamState:
        """One physics tick. vel_sp [F, 3]: world-frame velocity set-points (m/s), yaw rate 0.
        armed [F] bool (default all): a follower not armed gets no rotor thrust (its motors are
        stopped, as the firmware's stop set-point does after a landing)."""
        ix, cfg = self.index, self.cfg
        data = state.data
        s = self.sensors(data)
        step_one = lambda st, sp, v, q, g: cascade_step(cfg.cascade, st, sp, 0.0, v, q, g,  # noqa: E731
                                                        physics_hz=cfg.physics_hz)
        cascade, _, thrust = jax.vmap(step_one)(state.cascade, vel_sp, s.vel, s.quat, s.gyro)
        load = shoulder_load(data.actuator_force[ix.leg_act[:, 0]], self.stall_torque)
        a = ix.leader_qvel
        speed = jnp.maximum(jnp.max(jnp.abs(data.qvel[a:a + 6])), jnp.max(jnp.abs(data.qvel[ix.leg_qvel])))
        level = levelling_step(cfg.levelling, cfg.physics_hz, state.level, load, speed,
                               quat_tilt(self.leader_quat(data)))
        if armed is not None:
            thrust = jnp.where(armed[:, None], thrust, 0.0)
        ctrl = data.ctrl.at[ix.follower_act].set(thrust)
        ctrl = ctrl.at[ix.leg_act].set(leg_targets(cfg.levelling, self.legs, level.x))
        data = data.replace(ctrl=ctrl)
        wind = state.aero
        if self._external is not None:  # fixed at construction: system.aero on
            data, wind = self._external(model, data, wind)
        data = mjx.step(model, data)
        return TeamState(data=data, cascade=cascade, level=level, aero=wind)

    def rollout(self, model: mjx.Model, state: TeamState, vel_sp: jax.Array, record=None):
        """Scan `step` over vel_sp [T, F, 3]; returns (final state, record(state) stacked over T)."""
        record = record or (lambda st: None)

        def body(st, sp):
            st = self.step(model, st, sp)
            return st, record(st)

        return jax.lax.scan(body, state, vel_sp)
