"""Crazyflie controller_pid.c cascade as one pure, multi-rate JAX step.

velocity (100 Hz) -> attitude (500 Hz) -> attitude rate (500 Hz) -> legacy X mixer -> thrust.
`cascade_step` is called once per physics tick; which loops update on a tick is decided with
jnp.where on the tick counter held in the state, so one compiled step serves every tick and the
step vmaps over any batch of drones. Single drone shapes are documented; callers vmap.

Frames: world x/y/z with z up; body x forward, right-handed. The firmware's attitude uses the
LEGACY pitch sign (pitch_legacy = -pitch_right_handed, positive = nose up), and its rate loop is
fed (gyro.x, -gyro.y, gyro.z) in deg/s; we do the same conversion here.
"""
from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from . import motors as _motors
from .config import CascadeConfig
from .pid import PIDState, pid_init, pid_update

# Converts right-handed (roll, pitch, yaw) / body rates to the firmware's legacy convention.
_LEGACY = np.array([1.0, -1.0, 1.0], np.float32)
# controller_pid.c: `control->yaw = -control->yaw;` after the rate loop.
_NEGATE_YAW = np.array([1.0, 1.0, -1.0], np.float32)


@flax.struct.dataclass
class CascadeState:
    """Controller memory of one drone (leading batch axes allowed on every leaf).

    vel: PIDState [3] (x, y, z velocity; x/y in the body-yaw frame).
    att: PIDState [3] (roll, pitch_legacy, yaw) degrees.
    rate: PIDState [3] (roll, pitch_legacy, yaw) deg/s.
    attitude_des: [3] deg (roll, pitch_legacy, yaw): roll/pitch held from the last velocity
      update, yaw integrated from the yaw-rate set-point.
    thrust_pwm: [] thrust set-point in PWM units, held from the last velocity update.
    motor_pwm: [4] last mixer output, held between attitude/rate updates (only matters when
      physics_hz > att_hz).
    tick: [] int32 physics tick counter.
    """

    vel: PIDState
    att: PIDState
    rate: PIDState
    attitude_des: jax.Array
    thrust_pwm: jax.Array
    motor_pwm: jax.Array
    tick: jax.Array


def euler_from_quat(quat_wxyz) -> tuple[jax.Array, jax.Array, jax.Array]:
    """ZYX (yaw-pitch-roll) Euler angles in degrees of a unit quaternion [..., 4] (w, x, y, z).

    Returns (roll, pitch, yaw), each [...]; pitch is right-handed (positive = nose down).
    """
    q = jnp.asarray(quat_wxyz, jnp.float32)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = jnp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    # Clip: rounding can push |sin(pitch)| a hair over 1 near gimbal lock.
    pitch = jnp.arcsin(jnp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return jnp.rad2deg(roll), jnp.rad2deg(pitch), jnp.rad2deg(yaw)


def _legacy_attitude(quat_wxyz) -> jax.Array:
    """[..., 3] firmware state attitude (roll, pitch_legacy, yaw) in degrees."""
    return jnp.stack(euler_from_quat(quat_wxyz), axis=-1) * _LEGACY


def _legacy_gyro(gyro_body) -> jax.Array:
    """[..., 3] body rates rad/s -> firmware rate-loop input (gx, -gy, gz) deg/s."""
    return jnp.rad2deg(jnp.asarray(gyro_body, jnp.float32)) * _LEGACY


def _world_to_yaw_frame(v_world, yaw_deg) -> jax.Array:
    """Rotate world x/y by -yaw (position_controller_pid.c); z unchanged. [..., 3]."""
    yaw = jnp.deg2rad(yaw_deg)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    vx, vy = v_world[..., 0], v_world[..., 1]
    return jnp.stack([vx * c + vy * s, -vx * s + vy * c, v_world[..., 2]], axis=-1)


def cap_angle(angle) -> jax.Array:
    """controller_pid.c capAngle: wrap degrees into [-180, 180] by whole turns.

    In-range values pass through untouched (a mod-based wrap would round them in float32).
    """
    angle = jnp.asarray(angle, jnp.float32)
    # Same result as the firmware's `while (a > 180) a -= 360; while (a < -180) a += 360;`.
    down = angle - 360.0 * jnp.ceil((angle - 180.0) / 360.0)
    up = angle + 360.0 * jnp.ceil((-180.0 - angle) / 360.0)
    return jnp.where(angle > 180.0, down, jnp.where(angle < -180.0, up, angle))


def vz_integ_for_pwm(cfg: CascadeConfig, pwm) -> jax.Array:
    """vz integrator that makes the velocity loop output `pwm` at zero error (warm start).

    thrust = thrust_base + thrust_scale * ki_z * integ  =>  integ = (pwm - base) / (scale*ki_z).
    """
    if cfg.vel_z.ki == 0.0:
        raise ValueError("vel_z.ki is 0: the z integrator cannot hold a hover thrust")
    return (jnp.asarray(pwm, jnp.float32) - cfg.thrust_base) / (cfg.thrust_scale * cfg.vel_z.ki)


def init_state(
    cfg: CascadeConfig,
    yaw_deg=0.0,
    vz_integ=0.0,
    *,
    vel_world=None,
    quat_wxyz=None,
    gyro_body=None,
) -> CascadeState:
    """Reset state of one drone (vmap for batches).

    yaw_deg: [] initial yaw set-point (attitude_des yaw).
    vz_integ: [] z velocity integrator, e.g. vz_integ_for_pwm(cfg, hover_pwm(mass)).
    vel_world [3], quat_wxyz [4], gyro_body [3] (optional): current measurements, loaded into
      prev_measured so the first update has no derivative kick. Left None, prev_measured is 0 as
      after firmware pidReset; note that then a nonzero initial yaw gives a one-tick kick of
      att_yaw.kd * yaw / att_dt on the yaw-rate set-point.
    """
    yaw_deg = jnp.asarray(yaw_deg, jnp.float32)
    zeros3 = jnp.zeros(3, jnp.float32)

    att_meas = zeros3 if quat_wxyz is None else _legacy_attitude(quat_wxyz)
    if vel_world is None:
        vel_meas = zeros3
    else:
        meas_yaw = yaw_deg if quat_wxyz is None else att_meas[2]
        vel_meas = _world_to_yaw_frame(jnp.asarray(vel_world, jnp.float32), meas_yaw)
    rate_meas = zeros3 if gyro_body is None else _legacy_gyro(gyro_body)

    vel_integ = jnp.zeros(3, jnp.float32).at[2].set(jnp.asarray(vz_integ, jnp.float32))
    return CascadeState(
        vel=pid_init(vel_meas, vel_integ),
        att=pid_init(att_meas),
        rate=pid_init(rate_meas),
        attitude_des=jnp.stack([jnp.zeros_like(yaw_deg), jnp.zeros_like(yaw_deg), yaw_deg]),
        # Firmware actuatorThrust starts at 0; tick 0 runs the velocity loop before it's used.
        thrust_pwm=jnp.zeros((), jnp.float32),
        motor_pwm=jnp.zeros(4, jnp.float32),
        tick=jnp.zeros((), jnp.int32),
    )


def velocity_loop(
    cfg: CascadeConfig, state: PIDState, vel_sp_world, vel_world, yaw_deg
) -> tuple[PIDState, jax.Array, jax.Array, jax.Array]:
    """position_controller_pid.c velocityController (world set-point, as positionController
    rotates it when velocity_body is false).

    state: PIDState [3]; vel_sp_world, vel_world: [3] m/s; yaw_deg: [] measured yaw.
    Returns (state, roll_des [] deg, pitch_des_legacy [] deg, thrust [] PWM units).
    """
    sp = _world_to_yaw_frame(jnp.asarray(vel_sp_world, jnp.float32), yaw_deg)
    meas = _world_to_yaw_frame(jnp.asarray(vel_world, jnp.float32), yaw_deg)
    state, out = pid_update(cfg.vel_gains, cfg.vel_hz, state, sp, meas)
    # Forward velocity needs nose-down = negative legacy pitch; +y velocity needs negative roll.
    pitch = jnp.clip(-out[0], -cfg.rp_limit_deg, cfg.rp_limit_deg)
    roll = jnp.clip(-out[1], -cfg.rp_limit_deg, cfg.rp_limit_deg)
    thrust = out[2] * cfg.thrust_scale + cfg.thrust_base
    thrust = jnp.clip(jnp.maximum(thrust, cfg.thrust_min), 0.0, cfg.motors.pwm_max)
    return state, roll, pitch, thrust


def attitude_loop(cfg: CascadeConfig, state: PIDState, attitude_des, attitude_legacy):
    """attitudeControllerCorrectAttitudePID. [3] deg in (roll, pitch_legacy, yaw) -> [3] deg/s.

    Returns (state, rate_des [3])."""
    return pid_update(
        cfg.att_gains,
        cfg.att_hz,
        state,
        attitude_des,
        attitude_legacy,
        wrap_error=(False, False, True),
        wrap_delta=(False, False, cfg.wrap_yaw_derivative),
    )


def rate_loop(cfg: CascadeConfig, state: PIDState, rate_des, gyro_legacy_deg):
    """attitudeControllerCorrectRatePID + GetActuatorOutput + controller_pid.c yaw negation.

    rate_des, gyro_legacy_deg: [3] deg/s. Returns (state, control [3]) where control is
    (roll, pitch, -yaw) as int16-valued float32, ready for mix_legacy_x.
    """
    state, out = pid_update(cfg.rate_gains, cfg.att_hz, state, rate_des, gyro_legacy_deg)
    lim = cfg.rate_out_limit
    # saturateSignedInt16: clamp, then the (int16_t) cast truncates toward zero.
    out = jnp.trunc(jnp.clip(out, -lim, lim))
    return state, out * _NEGATE_YAW



def _select(pred, new, old):
    """Pytree-wise jnp.where: `new` where pred else `old` (pred broadcasts, e.g. [] under vmap)."""
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), new, old)


def cascade_step(
    cfg: CascadeConfig,
    state: CascadeState,
    vel_sp_world,
    yaw_rate_sp,
    vel_world,
    quat_wxyz,
    gyro_body,
    *,
    physics_hz: int,
) -> tuple[CascadeState, jax.Array, jax.Array]:
    """Advance the controller by one physics tick (1/physics_hz s).

    vel_sp_world: [3] m/s velocity set-point, world frame.
    yaw_rate_sp: [] deg/s yaw-rate set-point (integrated into the yaw angle set-point).
    vel_world: [3] m/s measured velocity, world frame.
    quat_wxyz: [4] attitude, body->world unit quaternion.
    gyro_body: [3] rad/s body angular velocity (right-handed).
    physics_hz: the rate this step is called at; cfg.att_hz and cfg.vel_hz must divide it.
    Returns (new_state, motor_pwm [4] in 0..65535, thrust_N [4] per motor, order M1..M4).
    cfg and physics_hz are static: close over them (functools.partial) or mark them static in jax.jit.
    """
    att_every, vel_every = cfg.ticks_per_update(physics_hz)
    tick = state.tick
    run_att = (tick % att_every) == 0
    run_vel = (tick % vel_every) == 0

    att_meas = _legacy_attitude(quat_wxyz)
    gyro = _legacy_gyro(gyro_body)

    # controller_pid.c order: yaw set-point integration, then position/velocity, then
    # attitude + rate, all on the same tick when their rates coincide.
    yaw_des = cap_angle(state.attitude_des[2] + jnp.asarray(yaw_rate_sp, jnp.float32) * cfg.att_dt)
    yaw_des = jnp.where(run_att, yaw_des, state.attitude_des[2])

    vel_state, roll_des, pitch_des, thrust = velocity_loop(
        cfg, state.vel, vel_sp_world, vel_world, att_meas[2]
    )
    vel_state = _select(run_vel, vel_state, state.vel)
    roll_des = jnp.where(run_vel, roll_des, state.attitude_des[0])
    pitch_des = jnp.where(run_vel, pitch_des, state.attitude_des[1])
    thrust = jnp.where(run_vel, thrust, state.thrust_pwm)
    attitude_des = jnp.stack([roll_des, pitch_des, yaw_des])

    att_state, rate_des = attitude_loop(cfg, state.att, attitude_des, att_meas)
    rate_state, control = rate_loop(cfg, state.rate, rate_des, gyro)
    motor_pwm = _motors.mix_legacy_x(thrust, control, cfg.motors.pwm_max)
    att_state, rate_state, motor_pwm = _select(
        run_att, (att_state, rate_state, motor_pwm), (state.att, state.rate, state.motor_pwm)
    )

    new_state = CascadeState(
        vel=vel_state,
        att=att_state,
        rate=rate_state,
        attitude_des=attitude_des,
        thrust_pwm=thrust,
        motor_pwm=motor_pwm,
        tick=tick + 1,
    )
    return new_state, motor_pwm, _motors.pwm_to_thrust(motor_pwm, cfg.motors)
