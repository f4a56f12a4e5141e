"""Tests of the JAX Crazyflie PID cascade against hand-computed firmware arithmetic."""
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morpholander_jax.config import ConfigError, validate
from morpholander_jax.control import (
    CascadeConfig,
    attitude_loop,
    PIDGains,
    cascade_step,
    euler_from_quat,
    hover_pwm,
    init_state,
    mix_legacy_x,
    pid_init,
    pid_update,
    pwm_to_rpm,
    pwm_to_thrust,
    rate_loop,
    thrust_to_pwm,
    velocity_loop,
    vz_integ_for_pwm,
)

CFG = CascadeConfig()
HZ = 500  # the physics rate the cascade is stepped at (SystemConfig's default)
# One compiled step for the whole module (cfg closed over statically).
STEP = jax.jit(functools.partial(cascade_step, CFG, physics_hz=HZ))
VEL_LOOP = jax.jit(functools.partial(velocity_loop, CFG))
RATE_LOOP = jax.jit(functools.partial(rate_loop, CFG))
MIX = jax.jit(mix_legacy_x)
ATT_LOOP = jax.jit(functools.partial(attitude_loop, CFG))

Z3 = np.zeros(3, np.float32)
Q_ID = np.array([1.0, 0.0, 0.0, 0.0], np.float32)


def quat_from_euler(roll, pitch, yaw):
    """ZYX Euler (deg, right-handed) -> unit quaternion wxyz."""
    r, p, y = (math.radians(a) / 2 for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        np.float32,
    )


def pid_stepper(gains, rate_hz, **kw):
    return jax.jit(functools.partial(pid_update, gains, rate_hz, **kw))


# --------------------------------------------------------------------------------------------
# 1. generic PID
# --------------------------------------------------------------------------------------------
def test_pid_p_plus_i_hand_numbers():
    step = pid_stepper(PIDGains(kp=25.0, ki=1.0, kd=0.0), 100.0)
    s = pid_init()
    # step 1: P = 25*0.2 = 5.0; integ = 0.2*0.01 = 0.002; I = 1*0.002 -> 5.002
    s, out = step(s, 0.2, 0.0)
    np.testing.assert_allclose(out, 5.002, rtol=1e-6)
    np.testing.assert_allclose(s.integ, 0.002, rtol=1e-6)
    # step 2: integ = 0.004 -> 5.004
    s, out = step(s, 0.2, 0.0)
    np.testing.assert_allclose(out, 5.004, rtol=1e-6)
    np.testing.assert_allclose(s.prev_measured, 0.0)


def test_pid_derivative_on_measurement():
    step = pid_stepper(PIDGains(kp=0.0, ki=0.0, kd=2.0), 100.0)
    s = pid_init()
    # measured 0 -> 0.1: deriv = -(0.1 - 0)/0.01 = -10, D = 2*-10 = -20 (opposes the motion)
    s, out = step(s, 0.1, 0.1)
    np.testing.assert_allclose(out, -20.0, rtol=1e-6)
    # a set-point step with a constant measurement gives no D kick
    s, out = step(s, 5.0, 0.1)
    np.testing.assert_allclose(out, 0.0, atol=1e-6)
    # starting from the measurement (not the firmware's 0) removes the first-update kick
    _, out = step(pid_init(measured=3.0), 0.0, 3.0)
    np.testing.assert_allclose(out, 0.0, atol=1e-6)
    _, out = step(pid_init(), 0.0, 3.0)  # firmware reset: -(3-0)/0.01*2 = -600
    np.testing.assert_allclose(out, -600.0, rtol=1e-6)


def test_pid_limits():
    # i_limit: integ = 100*0.01 = 1.0 -> clamped to 0.5, I = 0.5
    s, out = pid_stepper(PIDGains(0.0, 1.0, 0.0, i_limit=0.5), 100.0)(pid_init(), 100.0, 0.0)
    np.testing.assert_allclose([s.integ, out], [0.5, 0.5], rtol=1e-6)
    # i_limit 0 means unlimited
    s, out = pid_stepper(PIDGains(0.0, 1.0, 0.0, i_limit=0.0), 100.0)(pid_init(), 100.0, 0.0)
    np.testing.assert_allclose([s.integ, out], [1.0, 1.0], rtol=1e-6)
    # out_limit: 25*100 = 2500 -> 10, and -10 the other way
    step = pid_stepper(PIDGains(25.0, 0.0, 0.0, out_limit=10.0), 100.0)
    assert float(step(pid_init(), 100.0, 0.0)[1]) == 10.0
    assert float(step(pid_init(), -100.0, 0.0)[1]) == -10.0


def test_pid_yaw_error_wrap_and_vector_axes():
    gains = (PIDGains(1.0, 0.0, 0.0),) * 3
    step = pid_stepper(gains, 500.0, wrap_error=(False, False, True))
    s = pid_init(measured=np.array([-170.0, -170.0, -170.0], np.float32))
    _, out = step(s, jnp.array([170.0, 170.0, 170.0]), jnp.array([-170.0, -170.0, -170.0]))
    # 170 - (-170) = 340; only the yaw axis wraps it to -20
    np.testing.assert_allclose(out, [340.0, 340.0, -20.0], rtol=1e-6)


def test_pid_lpf2p_derivative():
    fs, fc = 100.0, 20.0
    step = pid_stepper(PIDGains(0.0, 0.0, 1.0, d_cutoff_hz=fc), fs)
    # filter.c: ohm = tan(pi/(fs/fc)), c = 1 + 2 cos(pi/4) ohm + ohm^2
    ohm = math.tan(math.pi * fc / fs)
    c = 1.0 + 2.0 * math.cos(math.pi / 4) * ohm + ohm**2
    b0, a1 = ohm**2 / c, 2.0 * (ohm**2 - 1.0) / c
    assert abs(b0 - 0.206572) < 1e-6  # 0.527864 / 2.555351
    # measured falls 0.01 per step -> raw deriv = -(-0.01)/0.01 = +1 every step
    s, outs = pid_init(), []
    for k in range(1, 61):
        s, out = step(s, 0.0, -0.01 * k)
        outs.append(float(out))
    # step 1: w1 = 1, y1 = b0*w1; step 2: w2 = 1 - a1*w1, y2 = b0*w2 + 2*b0*w1
    w1 = 1.0
    w2 = 1.0 - a1 * w1
    np.testing.assert_allclose(outs[0], b0 * w1, rtol=1e-5)
    np.testing.assert_allclose(outs[1], b0 * w2 + 2 * b0 * w1, rtol=1e-5)
    np.testing.assert_allclose(outs[-1], 1.0, rtol=1e-4)  # unit DC gain


# --------------------------------------------------------------------------------------------
# 2. saturation exactly as the firmware
# --------------------------------------------------------------------------------------------
def test_velocity_loop_thrust_saturation():
    vs = pid_init(np.zeros(3, np.float32))
    # vz error 1: PID = 25*1 + 15*(1*0.01) = 25.15 -> 36000 + 1000*25.15 = 61150
    _, _, _, thrust = VEL_LOOP(vs, jnp.array([0.0, 0.0, 1.0]), Z3, 0.0)
    np.testing.assert_allclose(thrust, 61150.0, rtol=1e-6)
    # huge: PID clipped to 32767/1000 -> 36000 + 32767 = 68767 -> saturated to 65535
    _, _, _, thrust = VEL_LOOP(vs, jnp.array([0.0, 0.0, 100.0]), Z3, 0.0)
    assert float(thrust) == 65535.0
    # vz error -1: 36000 - 25150 = 10850 -> floored at thrustMin 20000
    _, _, _, thrust = VEL_LOOP(vs, jnp.array([0.0, 0.0, -1.0]), Z3, 0.0)
    assert float(thrust) == 20000.0
    _, _, _, thrust = VEL_LOOP(vs, jnp.array([0.0, 0.0, -100.0]), Z3, 0.0)
    assert float(thrust) == 20000.0


def test_velocity_loop_roll_pitch_and_clamp():
    vs = pid_init(np.zeros(3, np.float32))
    # vx error 0.4: PID = 25*0.4 + 1*0.004 = 10.004 -> pitch_legacy = -10.004
    # vy error -0.2: PID = -5.002 -> roll = +5.002
    _, roll, pitch, _ = VEL_LOOP(vs, jnp.array([0.4, -0.2, 0.0]), Z3, 0.0)
    np.testing.assert_allclose([roll, pitch], [5.002, -10.004], rtol=1e-5)
    # PID output limit is 22 (20*1.1), then the attitude is constrained to +-20
    _, roll, pitch, _ = VEL_LOOP(vs, jnp.array([0.85, -100.0, 0.0]), Z3, 0.0)
    assert float(pitch) == -20.0 and float(roll) == 20.0
    # yaw 90: world +y is body forward, so it needs nose-down (negative legacy pitch)
    _, roll, pitch, _ = VEL_LOOP(vs, jnp.array([0.0, 0.4, 0.0]), Z3, 90.0)
    np.testing.assert_allclose([roll, pitch], [0.0, -10.004], rtol=1e-5, atol=1e-4)


def test_rate_loop_int16_saturation_and_truncation():
    rs = pid_init(np.zeros(3, np.float32))
    _, ctl = RATE_LOOP(rs, jnp.array([1e5, -1e5, 1e5]), Z3)
    # saturateSignedInt16 -> +-32767; yaw is then negated (control->yaw = -yaw)
    np.testing.assert_array_equal(ctl, [32767.0, -32767.0, -32767.0])
    # roll: 250*0.1234 + 500*(0.1234*0.002) = 30.85 + 0.1234 = 30.9734 -> (int16) 30
    # pitch: -30.9734 -> -30 (truncation toward zero)
    # yaw: 120*10 + 16.7*(10*0.002) = 1200.334 -> 1200 -> negated -1200
    _, ctl = RATE_LOOP(rs, jnp.array([0.1234, -0.1234, 10.0]), Z3)
    np.testing.assert_array_equal(ctl, [30.0, -30.0, -1200.0])


def test_rate_loop_gains_with_gyro_feedback():
    rs = pid_init(np.zeros(3, np.float32))
    _, ctl = RATE_LOOP(rs, Z3, jnp.array([4.1, -2.1, 10.0]))
    # roll:  e=-4.1: 250*-4.1 + 500*(-4.1*0.002) + 2.5*(-(4.1-0)/0.002) = -1025 - 4.1 - 5125
    #        = -6154.1 -> -6154
    # pitch: e=+2.1: 525 + 2.1 + 2.5*(2.1/0.002) = 3152.1 -> 3152
    # yaw:   e=-10: -1200 + 16.7*(-0.02) = -1200.334 -> -1200 -> negated +1200 (kd = 0)
    np.testing.assert_array_equal(ctl, [-6154.0, 3152.0, 1200.0])


def test_attitude_loop_hand_numbers_and_yaw_wrap():
    meas0 = jnp.array([0.0, 0.0, -170.0])
    s = pid_init(meas0)  # started at the measurement: no derivative kick
    s, rate = ATT_LOOP(s, jnp.array([10.0, -5.0, 170.0]), meas0)
    # roll 6*10 + 3*(10*0.002) = 60.06; pitch -30.03;
    # yaw error 170-(-170) = 340 -> wrapped -20: 6*-20 + 1*(-20*0.002) = -120.04
    np.testing.assert_allclose(rate, [60.06, -30.03, -120.04], rtol=1e-5)
    # yaw measured -170 -> -169: error 339 -> -21, P = -126, integ = -0.04 - 0.042 = -0.082,
    # D = 0.35 * (-(-169 - -170)/0.002) = 0.35 * -500 = -175  -> -301.082
    _, rate = ATT_LOOP(s, jnp.array([10.0, -5.0, 170.0]), jnp.array([0.0, 0.0, -169.0]))
    np.testing.assert_allclose(rate[2], -301.082, rtol=1e-5)


def test_yaw_derivative_across_180():
    des = jnp.array([0.0, 0.0, 180.0])
    s = pid_init(jnp.array([0.0, 0.0, -179.9]))
    meas = jnp.array([0.0, 0.0, 179.9])
    # firmware: delta = -(179.9 - -179.9) = -359.8 -> D = 0.35 * -359.8/0.002 = -62965 (spike)
    _, rate = ATT_LOOP(s, des, meas)
    p_i = 6 * 0.1 + 1 * (0.1 * 0.002)
    np.testing.assert_allclose(rate[2], p_i - 62965.0, rtol=1e-4)
    # opt-in wrap: the yaw really moved -0.2 deg (down through -180), delta = -359.8 wraps to
    # +0.2 -> D = 0.35 * 0.2/0.002 = +35 (opposes the motion)
    cfg = CascadeConfig(wrap_yaw_derivative=True)
    _, rate = jax.jit(functools.partial(attitude_loop, cfg))(s, des, meas)
    np.testing.assert_allclose(rate[2], p_i + 35.0, rtol=1e-3)


def test_mixer_hand_values_and_clipping():
    # r = trunc(10001/2) = 5000, p = trunc(-3001/2) = -1500, y = 2000
    m = MIX(30000.0, jnp.array([10001.0, -3001.0, 2000.0]))
    # m1 = T - r + p + y, m2 = T - r - p - y, m3 = T + r - p + y, m4 = T + r + p - y
    np.testing.assert_array_equal(m, [25500.0, 24500.0, 38500.0, 31500.0])
    # T=60000, r=p=10000, y=5000: m4 = 75000 -> 65535
    m = MIX(60000.0, jnp.array([20000.0, 20000.0, 5000.0]))
    np.testing.assert_array_equal(m, [65000.0, 35000.0, 65000.0, 65535.0])
    # T=1000, r=5000: m1 = m2 = -4000 -> 0
    m = MIX(1000.0, jnp.array([10000.0, 0.0, 0.0]))
    np.testing.assert_array_equal(m, [0.0, 0.0, 6000.0, 6000.0])


def test_cascade_thrust_saturation_end_to_end():
    s = init_state(CFG)
    s_up, pwm, _ = STEP(s, jnp.array([0.0, 0.0, 100.0]), 0.0, Z3, Q_ID, Z3)
    assert float(s_up.thrust_pwm) == 65535.0
    np.testing.assert_array_equal(pwm, [65535.0] * 4)
    s_dn, pwm, _ = STEP(s, jnp.array([0.0, 0.0, -100.0]), 0.0, Z3, Q_ID, Z3)
    assert float(s_dn.thrust_pwm) == 20000.0
    np.testing.assert_array_equal(pwm, [20000.0] * 4)
    s_rp, _, _ = STEP(s, jnp.array([100.0, 100.0, 0.0]), 0.0, Z3, Q_ID, Z3)
    np.testing.assert_array_equal(s_rp.attitude_des[:2], [-20.0, -20.0])


# --------------------------------------------------------------------------------------------
# 3. windup
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loop", ["vel", "att", "rate"])
def test_integrators_bounded_under_sustained_error(loop):
    gains = {"vel": CFG.vel_gains, "att": CFG.att_gains, "rate": CFG.rate_gains}[loop]
    rate = {"vel": CFG.vel_hz, "att": CFG.att_hz, "rate": CFG.att_hz}[loop]
    lim = np.array([g.i_limit for g in gains], np.float32)

    @jax.jit
    def run(sign):
        def body(s, _):
            s, _ = pid_update(gains, rate, s, sign * 1e3 * jnp.ones(3), jnp.zeros(3))
            return s, s.integ

        return jax.lax.scan(body, pid_init(np.zeros(3, np.float32)), None, length=1000)[1]

    for sign in (1.0, -1.0):
        integ = np.asarray(run(sign))
        # 1e3 * dt * 1000 >> limit, so an unclamped integrator would exceed it
        assert np.all(np.abs(integ) <= lim * (1 + 1e-6))
        np.testing.assert_allclose(integ[-1], sign * lim, rtol=1e-6)


def test_cascade_integrators_bounded():
    @jax.jit
    def run():
        def body(s, _):
            s, _, _ = cascade_step(CFG, s, jnp.array([1e4, -1e4, 1e4]), 0.0, Z3, Q_ID, Z3, physics_hz=HZ)
            return s, (s.vel.integ, s.att.integ, s.rate.integ)

        return jax.lax.scan(body, init_state(CFG), None, length=1000)[1]

    vel, att, rate = (np.asarray(a) for a in run())
    for arr, gains in ((vel, CFG.vel_gains), (att, CFG.att_gains), (rate, CFG.rate_gains)):
        assert np.all(np.abs(arr) <= np.array([g.i_limit for g in gains]) * (1 + 1e-6))
    # the sustained error really drives vel x/y/z, att roll/pitch and rate roll/pitch to the limit
    np.testing.assert_allclose(np.abs(vel[-1]), 5000.0, rtol=1e-6)
    np.testing.assert_allclose(np.abs(att[-1, :2]), 20.0, rtol=1e-6)
    np.testing.assert_allclose(np.abs(rate[-1, :2]), 33.3, rtol=1e-6)


# --------------------------------------------------------------------------------------------
# 4. multi-rate, one compilation
# --------------------------------------------------------------------------------------------
TRACES = {"n": 0}


def _counted_step(state, *args):
    TRACES["n"] += 1  # Python side effect: runs only while tracing
    return cascade_step(CFG, state, *args, physics_hz=HZ)


COUNTED_STEP = jax.jit(_counted_step)


def test_velocity_loop_held_between_updates_and_single_compile():
    s = init_state(CFG, 0.0, vz_integ_for_pwm(CFG, hover_pwm(0.027)))
    sp = jnp.array([0.3, -0.2, 0.1])
    prev = (np.asarray(s.attitude_des[:2]), float(s.thrust_pwm), np.asarray(s.vel.integ))
    prev_att_integ = np.asarray(s.att.integ)
    for k in range(12):
        vel = jnp.array([0.01 * k, -0.02 * k, 0.03 * k])
        s, _, _ = COUNTED_STEP(s, sp, 0.0, vel, Q_ID, Z3)
        assert int(s.tick) == k + 1
        cur = (np.asarray(s.attitude_des[:2]), float(s.thrust_pwm), np.asarray(s.vel.integ))
        same = [np.array_equal(a, b) for a, b in zip(cur, prev)]
        if k % 5 == 0:
            assert not any(same), f"velocity loop should update on tick {k}"
        else:
            assert all(same), f"velocity outputs must be held on tick {k}"
        # attitude/rate run every tick at physics_hz == 500
        assert not np.array_equal(np.asarray(s.att.integ), prev_att_integ)
        prev, prev_att_integ = cur, np.asarray(s.att.integ)
    # far-away tick values reuse the same executable
    for t in (1000, 12345, 2**30):
        # (same argument kinds as above: numpy vs jax arrays get separate C++ cache entries)
        s, _, _ = COUNTED_STEP(s.replace(tick=jnp.int32(t)), sp, 0.0, jnp.zeros(3), Q_ID, Z3)
    assert TRACES["n"] == 1
    assert COUNTED_STEP._cache_size() == 1


def test_attitude_rate_held_at_1khz_physics():
    assert CFG.ticks_per_update(1000) == (2, 10)
    step = jax.jit(functools.partial(cascade_step, CFG, physics_hz=1000))
    s = init_state(CFG)
    pwms = []
    for k in range(4):
        gyro = jnp.array([0.1 * (k + 1), 0.0, 0.0])  # changes every tick
        s, pwm, _ = step(s, Z3, 0.0, Z3, Q_ID, gyro)
        pwms.append(np.asarray(pwm))
    np.testing.assert_array_equal(pwms[1], pwms[0])
    np.testing.assert_array_equal(pwms[3], pwms[2])
    assert not np.array_equal(pwms[2], pwms[1])


def test_config_validation_and_hashable():
    with pytest.raises(ConfigError, match=r"^att_hz: must divide physics_hz = 750, got 500$"):
        CFG.ticks_per_update(750)
    with pytest.raises(ConfigError, match=r"^vel_hz: must divide physics_hz = 500, got 300$"):
        CascadeConfig(vel_hz=300).check_rate(HZ)
    with pytest.raises(ConfigError, match=r"^att_hz: must be > 0, got 0$"):
        validate(CascadeConfig(att_hz=0))
    assert hash(CascadeConfig()) == hash(CFG) and CascadeConfig() == CFG
    assert CascadeConfig(vel_hz=50) != CFG
    # firmware-derived velocity output limits: 20*1.1 and (65535/2 in C ints = 32767)/1000
    np.testing.assert_allclose([g.out_limit for g in CFG.vel_gains], [22.0, 22.0, 32.767])


# --------------------------------------------------------------------------------------------
# 5. signs
# --------------------------------------------------------------------------------------------
def test_euler_convention():
    # +10 deg about body y: x axis goes to (cos, 0, -sin): nose down = positive right-handed pitch
    r, p, y = euler_from_quat(quat_from_euler(0.0, 10.0, 0.0))
    np.testing.assert_allclose([r, p, y], [0.0, 10.0, 0.0], atol=1e-4)
    r, p, y = euler_from_quat(quat_from_euler(-15.0, 25.0, 170.0))
    np.testing.assert_allclose([r, p, y], [-15.0, 25.0, 170.0], atol=1e-3)


def _one_step(vel_sp=Z3, yaw_rate=0.0, quat=Q_ID, gyro=Z3):
    s = init_state(CFG, vel_world=Z3, quat_wxyz=quat, gyro_body=gyro)
    s, pwm, thrust = STEP(s, jnp.asarray(vel_sp, jnp.float32), yaw_rate, Z3, quat, gyro)
    return s, np.asarray(pwm), np.asarray(thrust)


def test_sign_forward_velocity_pitches_nose_down():
    s, pwm, thrust = _one_step(vel_sp=[1.0, 0.0, 0.0])
    assert float(s.attitude_des[1]) < 0.0  # legacy pitch; right-handed pitch demand > 0
    assert float(s.attitude_des[0]) == 0.0
    m1, m2, m3, m4 = pwm
    assert max(m1, m4) < min(m2, m3)  # back motors push more -> nose down -> thrust tilts +x
    assert m1 == m4 and m2 == m3
    assert max(thrust[[0, 3]]) < min(thrust[[1, 2]])


def test_sign_left_velocity_rolls_negative():
    s, pwm, _ = _one_step(vel_sp=[0.0, 1.0, 0.0])
    assert float(s.attitude_des[0]) < 0.0  # right-handed roll < 0: +y side down
    m1, m2, m3, m4 = pwm
    assert max(m3, m4) < min(m1, m2)


def test_sign_yaw_rate():
    s, pwm, _ = _one_step(yaw_rate=100.0)
    np.testing.assert_allclose(s.attitude_des[2], 100.0 * 0.002, rtol=1e-6)
    m1, m2, m3, m4 = pwm
    assert min(m2, m4) > max(m1, m3)  # CW props (M2, M4) speed up: CCW reaction on the body


def test_sign_attitude_and_gyro_feedback_restore():
    # nose down (+10 deg right-handed pitch): front motors must push more
    _, pwm, _ = _one_step(quat=quat_from_euler(0.0, 10.0, 0.0))
    assert min(pwm[[0, 3]]) > max(pwm[[1, 2]])
    # pitching nose down (+gyro y): same correction from the rate loop alone
    _, pwm, _ = _one_step(gyro=np.array([0.0, 1.0, 0.0], np.float32))
    assert min(pwm[[0, 3]]) > max(pwm[[1, 2]])
    # rolled left side up (+10 deg roll): +y motors (M3, M4) must push less
    _, pwm, _ = _one_step(quat=quat_from_euler(10.0, 0.0, 0.0))
    assert max(pwm[[2, 3]]) < min(pwm[[0, 1]])
    # yawed +10 deg with a 0 set-point: M1, M3 speed up to yaw back
    _, pwm, _ = _one_step(quat=quat_from_euler(0.0, 0.0, 10.0))
    assert min(pwm[[0, 2]]) > max(pwm[[1, 3]])


# --------------------------------------------------------------------------------------------
# 6. vmap
# --------------------------------------------------------------------------------------------
def test_vmap_worlds_followers_matches_unbatched():
    W, F = 3, 2
    rng = np.random.default_rng(0)
    yaw0 = rng.uniform(-180, 180, (W, F)).astype(np.float32)
    integ0 = rng.uniform(0.0, 0.3, (W, F)).astype(np.float32)
    s = jax.vmap(jax.vmap(lambda y, i: init_state(CFG, y, i)))(yaw0, integ0)
    # different ticks per element: some run the velocity loop on this call, some hold
    s = s.replace(tick=jnp.arange(W * F, dtype=jnp.int32).reshape(W, F) * 2)
    vsp = rng.normal(size=(W, F, 3)).astype(np.float32)
    yr = rng.normal(size=(W, F)).astype(np.float32) * 30
    vel = rng.normal(size=(W, F, 3)).astype(np.float32) * 0.3
    quat = np.stack([quat_from_euler(*rng.uniform(-10, 10, 2), yaw0[w, f]) for w in range(W) for f in range(F)])
    quat = quat.reshape(W, F, 4)
    gyro = rng.normal(size=(W, F, 3)).astype(np.float32) * 0.2

    batched = jax.jit(jax.vmap(jax.vmap(functools.partial(cascade_step, CFG, physics_hz=HZ))))
    bs, bpwm, bthr = batched(s, vsp, yr, vel, quat, gyro)
    assert bpwm.shape == (W, F, 4) and bthr.shape == (W, F, 4) and bs.vel.integ.shape == (W, F, 3)
    for w in range(W):
        for f in range(F):
            s_wf = jax.tree.map(lambda a: a[w, f], s)
            es, epwm, ethr = STEP(s_wf, vsp[w, f], yr[w, f], vel[w, f], quat[w, f], gyro[w, f])
            np.testing.assert_allclose(bpwm[w, f], epwm, atol=1.0)  # trunc may flip 1 LSB
            np.testing.assert_allclose(bthr[w, f], ethr, rtol=1e-4)
            jax.tree.map(
                lambda a, b: np.testing.assert_allclose(a[w, f], b, rtol=1e-4, atol=1e-3), bs, es
            )


# --------------------------------------------------------------------------------------------
# 7. PWM -> thrust
# --------------------------------------------------------------------------------------------
def test_pwm_thrust_model():
    # rpm = 0.2685*36000 + 4070.3 = 9666 + 4070.3 = 13736.3; thrust = 3.16e-10 * 13736.3^2
    np.testing.assert_allclose(pwm_to_rpm(36000.0), 13736.3, rtol=1e-6)
    np.testing.assert_allclose(pwm_to_thrust(36000.0), 3.16e-10 * 13736.3**2, rtol=1e-5)
    np.testing.assert_allclose(pwm_to_thrust(36000.0), 0.05963, rtol=1e-3)
    assert float(pwm_to_thrust(0.0)) == 0.0
    pwm = jnp.array([1000.0, 20000.0, 36000.0, 65535.0])
    np.testing.assert_allclose(thrust_to_pwm(pwm_to_thrust(pwm)), pwm, rtol=1e-5)
    assert float(thrust_to_pwm(10.0)) == 65535.0 and float(thrust_to_pwm(0.0)) == 0.0
    # hover: 0.027*9.81/4 = 0.066218 N -> rpm = sqrt(0.066218/3.16e-10) = 14475.8
    #        -> pwm = (14475.8 - 4070.3)/0.2685 = 38754
    h = float(hover_pwm(0.027, 9.81))
    assert 38700.0 < h < 38800.0
    np.testing.assert_allclose(h, (math.sqrt(0.027 * 9.81 / 4 / 3.16e-10) - 4070.3) / 0.2685, rtol=1e-5)


def test_hover_warm_start_holds_hover_thrust():
    h = hover_pwm(0.027, 9.81)
    s = init_state(CFG, 0.0, vz_integ_for_pwm(CFG, h))
    _, pwm, thrust = STEP(s, Z3, 0.0, Z3, Q_ID, Z3)
    np.testing.assert_allclose(pwm, np.trunc(float(h)) * np.ones(4), atol=1.0)
    np.testing.assert_allclose(float(jnp.sum(thrust)), 0.027 * 9.81, rtol=1e-3)
