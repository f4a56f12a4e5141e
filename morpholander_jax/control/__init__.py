"""Crazyflie firmware PID cascade (controller_pid.c) as pure JAX functions."""
from .cascade import (
    CascadeState,
    attitude_loop,
    cap_angle,
    cascade_step,
    euler_from_quat,
    init_state,
    rate_loop,
    velocity_loop,
    vz_integ_for_pwm,
)
from .config import CascadeConfig, MotorConfig, PIDGains
from .motors import hover_pwm, mix_legacy_x, pwm_to_rpm, pwm_to_thrust, rpm_to_thrust, thrust_to_pwm
from .pid import PIDState, lpf2p_apply, lpf2p_coeffs, pid_init, pid_update

__all__ = [
    "CascadeConfig",
    "CascadeState",
    "MotorConfig",
    "PIDGains",
    "PIDState",
    "attitude_loop",
    "cap_angle",
    "cascade_step",
    "euler_from_quat",
    "hover_pwm",
    "init_state",
    "lpf2p_apply",
    "lpf2p_coeffs",
    "mix_legacy_x",
    "pid_init",
    "pid_update",
    "pwm_to_rpm",
    "pwm_to_thrust",
    "rate_loop",
    "rpm_to_thrust",
    "thrust_to_pwm",
    "velocity_loop",
    "vz_integ_for_pwm",
]
