"""The MorphoLander team as one pure, jittable, vmappable step at the physics rate.

`Team(cfg)` loads the scene once, looks every index up by name, and composes the step from the
configuration; `step(model, state, vel_sp)` then runs, for one world,

  1. the Crazyflie PID cascade of every follower (vmapped over followers) on its true state,
     writing the rotor thrust commands (the rotor lag is the actuators' filter dynamics),
  2. Algorithm 1 on the leader's shoulder loads and the leg IK, writing the servo targets,
  3. one `mjx.step`.

The model is an argument so that per-world models (own terrain, masses, motor lag) batch with
`jax.vmap(step, in_axes=(model_axes, 0, 0))`.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from morpholander_jax.config import ConfigError, require, validate
from morpholander_jax.control import CascadeConfig, CascadeState, cascade_step, hover_pwm, init_state, vz_integ_for_pwm
from morpholander_jax.leader.kinematics import LegGeometry
from morpholander_jax.leader.levelling import (LevellingConfig, LevellingState, init_levelling, leg_targets,
                                               levelling_step, shoulder_load)
from morpholander_jax.sim import aero, scene, terrain
from morpholander_jax.sim.aero import AeroConfig, AeroState
from morpholander_jax.sim.terrain import TerrainConfig

GRAVITY = 9.81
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


class Team:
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
        hf = ix.hfield
        self.hfield_shape = (int(mj.hfield_nrow[hf]), int(mj.hfield_ncol[hf]))
        self._hfield_adr = int(mj.hfield_adr[hf])
        self.hfield_size = tuple(float(v) for v in mj.hfield_size[hf])  # sx, sy, elevation, base
        self.follower_actadr = jnp.asarray(mj.actuator_actadr[ix.follower_act])
        self.hull_half_height = float(mj.geom_size[ix.follower_geom[0], 2])
        # Horizontal radius that bounds a follower's geoms (the rotor discs' tips): each geom's
        # bounding sphere (geom_rbound) around its offset from the body centre.
        body = mj.geom_bodyid[ix.follower_geom[0]]
        own = mj.geom_bodyid == body
        self.hull_radius = float(np.max(np.linalg.norm(mj.geom_pos[own, :2], axis=-1) + mj.geom_rbound[own]))
        # Base-frame shoulder positions [4, 3] and radial directions [4, 2], for foot placement.
        self._shoulder = np.array(self.legs.shoulder_pos)
        self._radial = np.stack([np.cos(self.legs.leg_yaw), np.sin(self.legs.leg_yaw)], axis=-1)
        f = np.arange(3)
        self._fpos = ix.follower_qpos[:, None] + f
        self._fquat = ix.follower_qpos[:, None] + 3 + np.arange(4)
        self._fvel = ix.follower_qvel[:, None] + f
        self._fgyro = ix.follower_qvel[:, None] + 3 + f
        self.pad_half_box = np.array(mj.geom_size[ix.pad_geom])  # [2, 3] the pad boxes
        self.pad_half_size = self.pad_half_box[:, :2]  # [2, 2] x, y half widths
        self.base_half_size = np.array(mj.geom_size[ix.base_geom])  # [3] the leader base box
        self._external = self._aero_step() if cfg.aero.enabled else None

    # --- terrain ---------------------------------------------------------------------------
    def terrain_heights(self, key: jax.Array, cfg: TerrainConfig | None = None) -> jax.Array:
        """One random terrain [nrow, ncol] (m) drawn from the configured distribution."""
        sx, sy, _, _ = self.hfield_size
        return terrain.generate(key, cfg or self.cfg.terrain, *self.hfield_shape, sx, sy)

    def with_terrain(self, model: mjx.Model, heights: jax.Array) -> mjx.Model:
        """`model` with its hfield replaced by `heights` [nrow, ncol] (vmappable)."""
        data = terrain.to_hfield_data(heights, self.hfield_size[2])
        adr = self._hfield_adr
        return model.replace(hfield_data=model.hfield_data.at[adr:adr + data.shape[-1]].set(data))

    def with_terrains(self, model: mjx.Model, heights: jax.Array) -> tuple[mjx.Model, mjx.Model]:
        """A model batched over worlds by terrain only, and its vmap in_axes.

        heights [W, nrow, ncol]; only `hfield_data` gets a world axis, the rest is shared.
        """
        data = terrain.to_hfield_data(heights, self.hfield_size[2])
        adr = self._hfield_adr
        batched = jnp.broadcast_to(model.hfield_data, (heights.shape[0],) + model.hfield_data.shape)
        batched = batched.at[:, adr:adr + data.shape[-1]].set(data)
        axes = jax.tree.map(lambda _: None, model).replace(hfield_data=0)
        return model.replace(hfield_data=batched), axes

    # --- sensing -----------------------------------------------------------------------------
    def sensors(self, data: mjx.Data) -> FollowerSensors:
        return FollowerSensors(pos=data.qpos[self._fpos], quat=data.qpos[self._fquat],
                               vel=data.qvel[self._fvel], gyro=data.qvel[self._fgyro])

    def leader_quat(self, data: mjx.Data) -> jax.Array:
        a = self.index.leader_qpos
        return data.qpos[a + 3:a + 7]

    def pad_pos(self, data: mjx.Data) -> jax.Array:
        """Pad centres [2, 3] (top surface) in the world."""
        return data.site_xpos[self.index.pad_site]

    # --- reset -------------------------------------------------------------------------------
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

    def heights_of(self, model: mjx.Model) -> jax.Array:
        """The terrain heights [nrow, ncol] (m) stored in `model`'s hfield."""
        n = self.hfield_shape[0] * self.hfield_shape[1]
        adr = self._hfield_adr
        return model.hfield_data[adr:adr + n].reshape(self.hfield_shape) * self.hfield_size[2]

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

    # --- aerodynamics (system.aero) ------------------------------------------------------------
    def rotor_heights(self, model: mjx.Model, data: mjx.Data) -> jax.Array:
        """[F, 4] height (m) of each rotor above the surface right below it: the terrain, or the
        top of a leader pad where the rotor is over that pad."""
        ix = self.index
        sx, sy, _, _ = self.hfield_size
        rotor = data.site_xpos[ix.follower_rotor_site]  # [F, 4, 3]
        ground = terrain.height_at(self.heights_of(model), rotor[..., :2], sx, sy)
        pads = data.site_xpos[ix.pad_site]  # [2, 3] top centres
        rot = data.xmat[ix.leader_body]  # leader base to world
        local = jnp.einsum("ji,fkpj->fkpi", rot, rotor[:, :, None, :] - pads)  # [F, 4, 2, 3] in the pad frame
        over = jnp.all(jnp.abs(local[..., :2]) < self.pad_half_size, axis=-1) & (local[..., 2] > 0)
        surface = jnp.maximum(ground, jnp.max(jnp.where(over, pads[:, 2], -jnp.inf), axis=-1))
        return rotor[..., 2] - surface

    def _aero_step(self):
        """(model, data, aero state) -> (data with xfrc_applied on the followers, next aero state)."""
        ix, acfg = self.index, self.cfg.aero
        dt = 1.0 / self.cfg.physics_hz

        def external(model, data, wind: AeroState):
            s = self.sensors(data)
            rot = data.xmat[ix.follower_body]  # [F, 3, 3]
            thrust = data.actuator_force[ix.follower_act]  # [F, 4] rotor thrusts (N)
            force = jnp.zeros((ix.n_followers, 3))
            torque = jnp.zeros((ix.n_followers, 3))
            if acfg.ground_effect > 0:
                extra = aero.ground_effect_thrust(acfg, thrust, self.rotor_heights(model, data))  # [F, 4]
                f_rotor = extra[..., None] * rot[:, None, :, 2]  # along each body z, [F, 4, 3]
                arm = data.site_xpos[ix.follower_rotor_site] - data.xipos[ix.follower_body][:, None]
                force = force + f_rotor.sum(axis=1)
                torque = torque + jnp.cross(arm, f_rotor).sum(axis=1)
            if acfg.downwash > 0:
                force = force + aero.downwash_force(acfg, s.pos, thrust.sum(-1))
            if acfg.drag > 0:
                wind = aero.gust_step(acfg, wind, dt) if acfg.gust_std > 0 else wind
                force = force + aero.drag_force(acfg, rot, s.vel, wind.wind + wind.gust)
            xfrc = data.xfrc_applied.at[ix.follower_body].set(jnp.concatenate([force, torque], axis=-1))
            return data.replace(xfrc_applied=xfrc), wind

        return external

    def rollout(self, model: mjx.Model, state: TeamState, vel_sp: jax.Array, record=None):
        """Scan `step` over vel_sp [T, F, 3]; returns (final state, record(state) stacked over T)."""
        record = record or (lambda st: None)

        def body(st, sp):
            st = self.step(model, st, sp)
            return st, record(st)

        return jax.lax.scan(body, state, vel_sp)
