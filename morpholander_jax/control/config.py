"""Static configuration of the Crazyflie PID cascade and motor model.

Every literal gain and limit of the controller lives here. The defaults are the
bitcraze/crazyflie-firmware values (platform_defaults_cf2.h, position_controller_pid.c,
attitude_pid_controller.c, pid.c).

The dataclasses are frozen (hence hashable), so a config can be closed over or passed as a
static argument to `jax.jit`; all derived numbers (dt, tick strides, filter coefficients) are
Python floats/ints computed at trace time. The physics rate the cascade is stepped at is not
held here: it is the system's (`SystemConfig.physics_hz`), passed to `cascade_step`.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

from morpholander_jax.config import require


@dataclasses.dataclass(frozen=True)
class PIDGains:
    """Gains of one firmware `PidObject` axis.

    i_limit / out_limit: 0 means "no limit", as in pid.c. out_limit None means "derived by the
    caller" (the firmware overwrites the velocity PIDs' outputLimit on every call).
    d_cutoff_hz: cutoff of the lpf2p on the derivative; 0 disables the filter. The filter's
    sample rate and the PID dt both come from the loop rate, so neither is stored here.
    """

    kp: float
    ki: float
    kd: float
    i_limit: float = 0.0
    out_limit: Optional[float] = 0.0
    d_cutoff_hz: float = 0.0


@dataclasses.dataclass(frozen=True)
class MotorConfig:
    """PWM -> rpm -> thrust model of one Crazyflie 2.x motor/propeller."""

    # rpm = scale * pwm + const for pwm > 0: gym-pybullet-drones PWM2RPM_SCALE / PWM2RPM_CONST
    # (Crazyflie 2.x).
    pwm2rpm_scale: float = 0.2685
    pwm2rpm_const: float = 4070.3
    # thrust [N] = kf * rpm^2: gym-pybullet-drones cf2x.urdf `kf`, also the quadratic
    # coefficient used by drone-models cf2x_L250 `rpm2thrust` (per the brief; facts.md lists
    # drone-models' fit as -5.382e-7 rpm + 2.458e-10 rpm^2 -- check before relying on it).
    rpm2thrust_kf: float = 3.16e-10
    # uint16 PWM ceiling of the firmware power distribution (limitThrust).
    pwm_max: float = 65535.0


# Firmware pid.h DEFAULT_PID_INTEGRATION_LIMIT: pidInit's iLimit, kept by the velocity PIDs.
_DEFAULT_I_LIMIT = 5000.0
# position_controller_pid.c: velFiltEnable = true, velFiltCutoff = 20 Hz.
_VEL_D_CUTOFF_HZ = 20.0


@dataclasses.dataclass(frozen=True)
class CascadeConfig:
    """Gains, loop rates and limits of controller_pid.c (velocity -> attitude -> rate -> mixer).

    Units follow the firmware: velocity loop m/s in, degrees out; attitude loop degrees in,
    deg/s out; rate loop deg/s in, int16 actuator units out; thrust in PWM units (0..65535).
    """

    # Velocity loop (position_controller_pid.c). out_limit None: derived like the firmware,
    # x/y = rp_limit_deg * rp_limit_overhead, z = (pwm_max // 2) / thrust_scale.
    vel_x: PIDGains = PIDGains(25.0, 1.0, 0.0, _DEFAULT_I_LIMIT, None, _VEL_D_CUTOFF_HZ)
    vel_y: PIDGains = PIDGains(25.0, 1.0, 0.0, _DEFAULT_I_LIMIT, None, _VEL_D_CUTOFF_HZ)
    vel_z: PIDGains = PIDGains(25.0, 15.0, 0.0, _DEFAULT_I_LIMIT, None, _VEL_D_CUTOFF_HZ)
    # Attitude loop (PID_ROLL_*, PID_PITCH_*, PID_YAW_*): no output limit, no D filter.
    att_roll: PIDGains = PIDGains(6.0, 3.0, 0.0, 20.0)
    att_pitch: PIDGains = PIDGains(6.0, 3.0, 0.0, 20.0)
    att_yaw: PIDGains = PIDGains(6.0, 1.0, 0.35, 360.0)
    # Rate loop (PID_*_RATE_*): output saturation is rate_out_limit, not a PID out_limit.
    rate_roll: PIDGains = PIDGains(250.0, 500.0, 2.5, 33.3)
    rate_pitch: PIDGains = PIDGains(250.0, 500.0, 2.5, 33.3)
    rate_yaw: PIDGains = PIDGains(120.0, 16.7, 0.0, 166.7)

    # Loop rates [Hz], each dividing the physics rate the cascade is stepped at; the firmware
    # runs attitude+rate at 500 Hz and position/velocity at 100 Hz.
    att_hz: int = 500
    vel_hz: int = 100

    # position_controller_pid.c rLimit = pLimit = 20 deg, rpLimitOverhead = 1.10.
    rp_limit_deg: float = 20.0
    rp_limit_overhead: float = 1.10
    # position_controller_pid.c thrustBase / thrustMin / thrustScale.
    thrust_base: float = 36000.0
    thrust_min: float = 20000.0
    thrust_scale: float = 1000.0
    # attitude_pid_controller.c saturateSignedInt16: +-INT16_MAX (it avoids INT16_MIN so the
    # later `control->yaw = -yaw` cannot overflow).
    rate_out_limit: float = 32767.0
    # Firmware differentiates the raw yaw measurement, so crossing +-180 deg gives a one-tick
    # yaw-rate spike of kd*360/dt. False keeps that; True wraps the yaw delta into [-180, 180].
    wrap_yaw_derivative: bool = False

    motors: MotorConfig = MotorConfig()

    def validate(self):
        for name in ("att_hz", "vel_hz"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")

    def check_rate(self, physics_hz: int) -> None:
        """ConfigError naming the loop rate that does not divide `physics_hz`."""
        for name in ("att_hz", "vel_hz"):
            rate = getattr(self, name)
            require(rate > 0 and physics_hz % rate == 0, name, f"must divide physics_hz = {physics_hz}, got {rate}")

    # --- derived, static ---------------------------------------------------------------
    @property
    def att_dt(self) -> float:
        return 1.0 / self.att_hz

    @property
    def vel_dt(self) -> float:
        return 1.0 / self.vel_hz

    def ticks_per_update(self, physics_hz: int) -> tuple[int, int]:
        """Physics ticks per attitude/rate update and per velocity update at `physics_hz`."""
        self.check_rate(physics_hz)
        return physics_hz // self.att_hz, physics_hz // self.vel_hz

    @property
    def vel_gains(self) -> tuple[PIDGains, PIDGains, PIDGains]:
        """(x, y, z) velocity gains with the firmware-derived output limits filled in."""
        # C: UINT16_MAX / 2 / thrustScale is integer division first -> 32767 / 1000 = 32.767.
        derived = (
            self.rp_limit_deg * self.rp_limit_overhead,
            self.rp_limit_deg * self.rp_limit_overhead,
            (int(self.motors.pwm_max) // 2) / self.thrust_scale,
        )
        return tuple(
            g if g.out_limit is not None else dataclasses.replace(g, out_limit=lim)
            for g, lim in zip((self.vel_x, self.vel_y, self.vel_z), derived)
        )

    @property
    def att_gains(self) -> tuple[PIDGains, PIDGains, PIDGains]:
        return (self.att_roll, self.att_pitch, self.att_yaw)

    @property
    def rate_gains(self) -> tuple[PIDGains, PIDGains, PIDGains]:
        return (self.rate_roll, self.rate_pitch, self.rate_yaw)
