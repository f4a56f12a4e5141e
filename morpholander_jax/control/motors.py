"""Legacy X power distribution and the Crazyflie 2.x PWM -> thrust model.

Motor layout (x forward, z up, right-handed): M1 front-right (+x,-y), M2 back-right (-x,-y),
M3 back-left (-x,+y), M4 front-left (+x,+y). Motor arrays are [..., 4] in order M1..M4.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from .config import MotorConfig

_DEFAULT_MOTORS = MotorConfig()


def mix_legacy_x(thrust, control, pwm_max: float = _DEFAULT_MOTORS.pwm_max) -> jax.Array:
    """power_distribution_stock.c (QUAD_FORMATION_X, legacy) -> motor PWM [..., 4].

    thrust: [...] PWM units (float, as control->thrust).
    control: [..., 3] (roll, pitch, yaw) actuator commands, yaw already negated as in
      controller_pid.c (`control->yaw = -control->yaw`).
    Returns integer-valued float32 PWM in [0, pwm_max].
    """
    thrust = jnp.asarray(thrust, jnp.float32)
    control = jnp.asarray(control, jnp.float32)
    # Firmware: `int16_t r = control->roll / 2.0f;` -> truncation toward zero.
    r = jnp.trunc(control[..., 0] / 2.0)
    p = jnp.trunc(control[..., 1] / 2.0)
    y = control[..., 2]
    m = jnp.stack(
        [thrust - r + p + y, thrust - r - p - y, thrust + r - p + y, thrust + r + p - y], axis=-1
    )
    # limitThrust(int32_t): the float sum is truncated to an integer, then clamped to uint16.
    return jnp.clip(jnp.trunc(m), 0.0, pwm_max)


def pwm_to_rpm(pwm, motors: MotorConfig = _DEFAULT_MOTORS) -> jax.Array:
    """rpm = scale*pwm + const for pwm > 0, else 0 (gym-pybullet-drones PWM2RPM_SCALE/CONST)."""
    pwm = jnp.asarray(pwm, jnp.float32)
    return jnp.where(pwm > 0.0, motors.pwm2rpm_scale * pwm + motors.pwm2rpm_const, 0.0)


def rpm_to_thrust(rpm, motors: MotorConfig = _DEFAULT_MOTORS) -> jax.Array:
    """Thrust per motor [N] = kf * rpm^2 (gym-pybullet-drones cf2x.urdf kf; drone-models
    cf2x_L250 rpm2thrust quadratic coefficient)."""
    rpm = jnp.asarray(rpm, jnp.float32)
    return motors.rpm2thrust_kf * rpm * rpm


def pwm_to_thrust(pwm, motors: MotorConfig = _DEFAULT_MOTORS) -> jax.Array:
    """Thrust per motor [N] for PWM in 0..pwm_max; shape of pwm."""
    return rpm_to_thrust(pwm_to_rpm(pwm, motors), motors)


def thrust_to_pwm(thrust, motors: MotorConfig = _DEFAULT_MOTORS) -> jax.Array:
    """Inverse of pwm_to_thrust, clipped to [0, pwm_max]; shape of thrust.

    Thrusts below kf*const^2 (~5.2 mN, the thrust of the smallest nonzero PWM) map to PWM 0,
    i.e. to zero thrust: the model has a dead band there.
    """
    thrust = jnp.maximum(jnp.asarray(thrust, jnp.float32), 0.0)
    rpm = jnp.sqrt(thrust / motors.rpm2thrust_kf)
    pwm = (rpm - motors.pwm2rpm_const) / motors.pwm2rpm_scale
    return jnp.clip(pwm, 0.0, motors.pwm_max)


def hover_pwm(mass, g: float = 9.81, motors: MotorConfig = _DEFAULT_MOTORS) -> jax.Array:
    """PWM at which four equal motors carry mass*g (e.g. ~38.75k for 0.027 kg)."""
    return thrust_to_pwm(jnp.asarray(mass, jnp.float32) * g / 4.0, motors)
