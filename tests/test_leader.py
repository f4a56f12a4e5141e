"""Algorithm 1 decisions on hand-made load sequences, and the leg IK."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morpholander_jax.config import ConfigError
from morpholander_jax.leader import LegGeometry, leg_fk, leg_ik
from morpholander_jax.leader.levelling import (LevellingConfig, foot_lift, init_levelling, leg_targets,
                                               levelling_step, revert_decision, shoulder_load,
                                               update_setpoint)
from morpholander_jax.sim import scene

CFG = LevellingConfig(start_time=0.0)
HZ = 500


@pytest.fixture(scope="module")
def geom():
    model = scene.load_model(2)
    return LegGeometry.from_model(model, scene.SceneIndex.from_model(model))


def test_thresholds_hand_values():
    x = jnp.array([0.0, 50.0, 95.0, 3.0, 50.0, 50.0, 50.0, 50.0])
    load = jnp.array([5.0, 15.0, 10.0, -9.0, -4.0, 4.99, 15.01, -3.99])
    got = update_setpoint(CFG, x, load)
    # in band raise +10 (clamped at 100), in band lower -5 (clamped at 0), outside: unchanged
    np.testing.assert_array_equal(got, [10.0, 60.0, 100.0, 0.0, 45.0, 50.0, 50.0, 50.0])


def test_sampling_and_window_average():
    """Decisions every 25 ticks on the mean of the last 3 samples (0.05 s, 0.15 s at 500 Hz)."""
    state = init_levelling(CFG)
    step = jax.jit(lambda st, ld: levelling_step(CFG, HZ, st, ld))
    history = []
    # Leg 0 reads 12 % for the first 2 samples then 0: mean over the window drops out of band
    # only once both 12s left the last-3 window... leg 1 reads 6 % always, leg 2 -6 %, leg 3 30 %.
    for tick in range(8 * 25):
        sample_idx = tick // 25
        l0 = 12.0 if sample_idx < 2 else 0.0
        state = step(state, jnp.array([l0, 6.0, -6.0, 30.0]))
        history.append(np.asarray(state.x))
    history = np.array(history)
    # x changes only on sampling ticks
    changes = np.nonzero(np.any(np.diff(history, axis=0) != 0, axis=1))[0] + 1
    assert set(changes % 25) == {0}
    per_sample = history[::25]
    # leg 0: means 12, 12, 8, 4 (0,12,12 / 3 = 8 in band; 0,0,12 -> 4 out) -> raised 3 times
    np.testing.assert_array_equal(per_sample[:, 0], [10, 20, 30, 30, 30, 30, 30, 30])
    np.testing.assert_array_equal(per_sample[:, 1], np.minimum(10 * np.arange(1, 9), 100))
    np.testing.assert_array_equal(per_sample[:, 2], np.zeros(8))  # lowering clamps at 0
    np.testing.assert_array_equal(per_sample[:, 3], np.zeros(8))  # 30 %: motion, ignored


def test_start_time_holds_decisions():
    cfg = LevellingConfig(start_time=0.2)
    step = jax.jit(lambda st, ld: levelling_step(cfg, HZ, st, ld))
    state = init_levelling(cfg)
    for _ in range(99):
        state = step(state, jnp.full(4, 10.0))
    assert float(state.x[0]) == 0.0
    for _ in range(2):
        state = step(state, jnp.full(4, 10.0))
    assert float(state.x[0]) == 10.0  # the decision at tick 100 (0.2 s)


def test_load_sign():
    # The shoulder holding the ground's upward push applies a negative joint torque: positive load.
    np.testing.assert_allclose(shoulder_load(jnp.array([-0.1, 0.25]), jnp.array([2.5, 2.5])), [4.0, -10.0])


def test_ik_round_trip_on_vertical_line(geom):
    lift = jnp.linspace(0.0, CFG.max_lift, 21)
    u = jnp.full_like(lift, CFG.foot_offset)
    w = -CFG.stance_depth + lift
    q1, q2 = leg_ik(geom, u, w)
    fu, fw = leg_fk(geom, q1, q2)
    assert float(jnp.max(jnp.abs(fu - u))) < 1e-3 and float(jnp.max(jnp.abs(fw - w))) < 1e-3
    assert bool(jnp.all(q2 < 0))  # knee-up branch


def test_leg_targets_match_mujoco_fk(geom):
    """Setting the IK targets in C MuJoCo puts every foot on its vertical line, 0..10 cm up."""
    import mujoco
    model = scene.load_model(2)
    ix = scene.SceneIndex.from_model(model)
    data = mujoco.MjData(model)
    for x in (0.0, 40.0, 100.0):
        data.qpos[ix.leg_qpos] = np.asarray(leg_targets(CFG, geom, jnp.full(4, x)))
        mujoco.mj_kinematics(model, data)
        base = data.xpos[ix.leader_body]
        foot = data.site_xpos[ix.foot_site] - base
        shoulder = np.array(geom.shoulder_pos)
        radial = np.linalg.norm(foot[:, :2], axis=1) - np.linalg.norm(shoulder[:, :2], axis=1)
        np.testing.assert_allclose(radial, CFG.foot_offset, atol=1e-3)
        np.testing.assert_allclose(foot[:, 2] - shoulder[:, 2], -CFG.stance_depth + x / 100 * CFG.max_lift, atol=1e-3)


def test_still_gate_skips_decisions_while_moving():
    cfg = LevellingConfig(start_time=0.0, still_speed=0.02)
    step = jax.jit(lambda st, ld, v: levelling_step(cfg, HZ, st, ld, v))
    state = init_levelling(cfg)
    state = step(state, jnp.full(4, 10.0), 0.5)  # tick 0 samples, but the leader is moving
    assert float(state.x[0]) == 0.0
    literal = LevellingConfig(start_time=0.0, still_speed=0.0)  # <= 0: the paper's rule as is
    state = levelling_step(literal, HZ, init_levelling(literal), jnp.full(4, 10.0), 0.5)
    assert float(state.x[0]) == 10.0


def test_tilt_gate_skips_decisions_while_level():
    """A level leader decides nothing (without the gate, a level leader whose feet all read the
    standing load inside the raise band raises all four to the limit); a tilted one runs
    Algorithm 1; tilt_gate <= 0 is the paper's rule."""
    cfg = LevellingConfig(start_time=0.0, still_speed=0.0, tilt_gate=0.5)
    load = jnp.full(4, 10.0)  # in the raise band
    level = levelling_step(cfg, HZ, init_levelling(cfg), load, 0.0, np.radians(0.4))
    tilted = levelling_step(cfg, HZ, init_levelling(cfg), load, 0.0, np.radians(0.6))
    off = dataclasses.replace(cfg, tilt_gate=0.0)
    literal = levelling_step(off, HZ, init_levelling(off), load, 0.0, 0.0)
    assert [float(level.x[0]), float(tilted.x[0]), float(literal.x[0])] == [0.0, 10.0, 10.0]


def test_tilt_revert_moves_one_leg_and_undoes_what_does_not_level():
    """tilt_revert by hand: one leg at a time (the deepest in its band), kept if the tilt fell
    by more than revert_margin, else undone and barred; a kept improvement clears the bars."""
    cfg = LevellingConfig(start_time=0.0, still_speed=0.0, tilt_revert=True, revert_margin=0.05)
    load = jnp.array([8.0, 12.0, -6.0, 0.0])  # legs 0 and 1 in the raise band (1 deeper), 2 in the lower band at x = 0
    state = init_levelling(cfg)

    def decide(state, tilt_deg, load=load):
        x, last, ref, barred = revert_decision(cfg, state, load, jnp.float32(np.radians(tilt_deg)))
        return state.replace(x=x, last=last, ref_tilt=ref, barred=barred)

    s1 = decide(state, 2.0)  # leg 1 raised alone (Algorithm 1 would raise legs 0 and 1)
    np.testing.assert_array_equal(s1.x, [0.0, 10.0, 0.0, 0.0])
    s2 = decide(s1, 2.5)  # the tilt rose: undone, leg 1's raise barred
    np.testing.assert_array_equal(s2.x, [0.0, 0.0, 0.0, 0.0])
    assert np.asarray(s2.barred).tolist() == [[False, False], [True, False], [False, False], [False, False]]
    s3 = decide(s2, 2.5)  # the next candidate: leg 0
    np.testing.assert_array_equal(s3.x, [10.0, 0.0, 0.0, 0.0])
    s4 = decide(s3, 2.47)  # 0.03 deg lower is within the margin: undone as well
    np.testing.assert_array_equal(s4.x, [0.0, 0.0, 0.0, 0.0])
    assert bool(s4.barred[0, 0]) and bool(s4.barred[1, 0])
    s5 = decide(s4, 2.5)  # nothing left to try: settled, nothing moves
    np.testing.assert_array_equal(s5.x, s4.x)
    np.testing.assert_array_equal(s5.last, np.zeros(4))
    # a move that levels is kept and clears the bars
    kept = decide(decide(init_levelling(cfg), 2.0), 1.0)
    np.testing.assert_array_equal(kept.x, [0.0, 10.0, 0.0, 0.0])
    assert not np.any(np.asarray(kept.barred))
    # through levelling_step: below the tilt gate no decision is made, above it one leg moves
    step = jax.jit(lambda st, ld, t: levelling_step(cfg, HZ, st, ld, 0.0, t))
    level = step(init_levelling(cfg), load, np.radians(0.3))
    tilted = step(init_levelling(cfg), load, np.radians(2.0))
    np.testing.assert_array_equal(level.x, np.zeros(4))
    np.testing.assert_array_equal(tilted.x, [0.0, 10.0, 0.0, 0.0])


def test_tilt_revert_needs_a_margin_of_at_least_zero():
    with pytest.raises(ConfigError, match="revert_margin"):
        LevellingConfig(revert_margin=-0.1).validate()


def test_foot_lift_in_metres():
    """Set-points are segments (100 = 10 cm); evaluation records and plots them as lifts in m."""
    np.testing.assert_allclose(foot_lift(LevellingConfig(), jnp.array([0.0, 55.0, 100.0])), [0.0, 0.055, 0.10])
