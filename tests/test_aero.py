"""Aerodynamic effects: each force against hand-computed values, off means the base dynamics,
and hover thrust near the ground drops as the ground-effect model predicts."""
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morpholander_jax.config import ConfigError, validate
from morpholander_jax.sim import aero
from morpholander_jax.sim.aero import AeroConfig
from morpholander_jax.system import SystemConfig, Team
from morpholander_jax.system.team import GRAVITY

ON = AeroConfig(ground_effect=1.0, downwash=1.0, drag=1.0)


def test_ground_effect_by_hand():
    c = ON
    thrust = jnp.array([0.07, 0.07, 0.07])
    h = jnp.array([0.08, 0.2, 0.005])
    got = np.asarray(aero.ground_effect_thrust(c, thrust, h))
    expect = 0.07 * 11.36859 * (0.023135 / (4 * np.array([0.08, 0.2, 0.005]))) ** 2
    assert got[0] == pytest.approx(expect[0], rel=1e-5) and got[0] > 0.004
    assert got[1] == pytest.approx(expect[1], rel=1e-5)
    assert got[2] == pytest.approx(0.148 / 15, rel=1e-6)  # the cap (gym-pybullet-drones' height clip)
    half = aero.ground_effect_thrust(dataclasses.replace(c, ground_effect=0.5), thrust, h)
    assert np.allclose(np.asarray(half), 0.5 * got)


def test_downwash_by_hand():
    pos = jnp.array([[0.0, 0.0, 0.5], [0.05, 0.0, 1.1], [3.0, 0.0, 0.1]])
    thrust = jnp.array([0.28, 0.5, 0.28])
    f = np.asarray(aero.downwash_force(ON, pos, thrust))
    dz, dxy = 0.6, 0.05
    alpha = 2267.18 * (0.023135 / (4 * dz)) ** 2  # 0.21 N: below the upper drone's 0.5 N
    beta = 0.16 * dz - 0.11
    assert f[0, 2] == pytest.approx(-alpha * math.exp(-0.5 * (dxy / beta) ** 2), rel=1e-4)
    assert np.all(f[1] == 0.0)  # nothing above the upper drone
    far = 2267.18 * (0.023135 / (4 * 1.0)) ** 2 * math.exp(-0.5 * (3.05 / (0.16 * 1.0 - 0.11)) ** 2)
    assert f[2, 2] == pytest.approx(-far, abs=1e-12)  # 3 m aside: negligible
    assert np.all(f[:, :2] == 0.0)
    # close below: alpha (7.6 N at 10 cm) is capped at the upper drone's thrust
    close = np.asarray(aero.downwash_force(ON, jnp.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.6]]), jnp.array([0.3, 0.3])))
    assert close[0, 2] == pytest.approx(-0.3, rel=1e-5)
    # side by side, 2 mm apart in height (on the pads): ramped to almost nothing
    side = np.asarray(aero.downwash_force(ON, jnp.array([[0.0, 0.11, 0.25], [0.0, -0.11, 0.252]]), jnp.array([0.3, 0.3])))
    cap = 0.3 * math.exp(-0.5 * (0.22 / (0.16 * 0.002 - 0.11)) ** 2)
    assert side[0, 2] == pytest.approx(-0.002 / 0.05 * cap, rel=1e-4) and abs(side[0, 2]) < 0.002


def test_drag_by_hand():
    yaw90 = jnp.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    roll90 = jnp.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # body z along world y
    rot = jnp.stack([yaw90, roll90])
    vel = jnp.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    f = np.asarray(aero.drag_force(ON, rot, vel, jnp.zeros(3)))
    assert np.allclose(f[0], [-0.0147, 0.0, 0.0], atol=1e-7)  # xy drag is yaw-invariant
    assert np.allclose(f[1], [0.0, 2 * -0.0128, 0.0], atol=1e-7)  # world y is the rolled body's z
    wind = np.asarray(aero.drag_force(ON, rot, jnp.zeros((2, 3)), jnp.array([3.0, 0.0, 0.0])))
    assert np.allclose(wind[0], [3 * 0.0147, 0.0, 0.0], atol=1e-7)  # still air pushes a still drone downwind


def test_gusts_have_the_configured_statistics():
    c = AeroConfig(drag=1.0, gust_std=0.5, gust_tau=0.2)
    st = aero.init_state(c, jax.random.PRNGKey(0))

    def body(s, _):
        s = aero.gust_step(c, s, 0.002)
        return s, s.gust

    _, g = jax.lax.scan(body, st, None, length=100_000)
    g = np.asarray(g)
    assert np.std(g) == pytest.approx(0.5, rel=0.1)
    lag = round(0.2 / 0.002)
    r = np.mean([np.corrcoef(g[:-lag, i], g[lag:, i])[0, 1] for i in range(3)])
    assert r == pytest.approx(math.exp(-1.0), abs=0.1)
    winds = np.stack([aero.init_state(AeroConfig(drag=1, wind_speed=2.0), k).wind
                      for k in jax.random.split(jax.random.PRNGKey(1), 64)])
    speeds = np.linalg.norm(winds, axis=-1)
    assert speeds.max() <= 2.0 and speeds.max() > 1.5 and np.all(winds[:, 2] == 0.0)


def test_wind_without_drag_is_a_config_error():
    with pytest.raises(ConfigError, match="wind_speed"):
        validate(SystemConfig(aero=AeroConfig(wind_speed=1.0)))


START = [[0.6, 0.5, 0.06], [0.6, -0.5, 0.06]]  # two followers 6 cm above flat ground, 1 m apart


def _hovering(cfg: SystemConfig, start):
    """(team, its model, a state whose followers hover at `start` over flat ground)."""
    team = Team(cfg)
    m = team.mjx_model
    return team, m, team.init(m, jnp.zeros(team.hfield_shape), jnp.asarray(start), hover=jnp.array(True))


def _hover_rollout(cfg: SystemConfig, start, ticks=750, vel_sp=None):
    team, m, st = _hovering(cfg, start)
    sp = jnp.zeros((ticks, team.index.n_followers, 3)) if vel_sp is None else vel_sp

    def record(s):
        return (team.sensors(s.data).pos, s.data.actuator_force[team.index.follower_act].sum(-1),
                team.rotor_heights(m, s.data), s.data.xfrc_applied)

    final, rec = jax.jit(lambda s: team.rollout(m, s, sp, record))(st)
    return team, final, rec


def _rollout_program(cfg: SystemConfig, ticks=5) -> str:
    """The jaxpr of `ticks` ticks of the team's rollout from START: equal programs give equal numbers."""
    team, m, st = _hovering(cfg, START)
    return str(jax.make_jaxpr(lambda s: team.rollout(m, s, jnp.zeros((ticks, team.index.n_followers, 3)))[0])(st))


@pytest.fixture(scope="module")
def hovers():
    """Two followers starting to hover at START, 1.5 s, with ground effect and without."""
    return _hover_rollout(SystemConfig(), START), _hover_rollout(SystemConfig(aero=AeroConfig(ground_effect=1.0)), START)


@pytest.mark.timeout(900)
def test_off_is_exactly_the_base_dynamics(hovers):
    """Aero parameters with every scale 0 add nothing: no external-force hook and the very
    program (jaxpr) of the base dynamics; and the default hover applies no external force."""
    (_, _, rec_off), _ = hovers
    zero = SystemConfig(aero=AeroConfig(gust_tau=5.0, ground_coeff=3.0))
    assert Team(zero)._external is None
    base = _rollout_program(SystemConfig())
    assert _rollout_program(zero) == base
    assert _rollout_program(SystemConfig(aero=AeroConfig(ground_effect=1.0))) != base
    assert not np.any(np.asarray(rec_off[3]))


@pytest.mark.timeout(900)
def test_hover_thrust_drops_near_ground_as_predicted(hovers):
    (team, _, rec_off), (_, _, rec_ge) = hovers
    mass = np.asarray(team.mjx_model.body_mass[team.index.follower_body])
    weight = mass * GRAVITY
    tail = slice(-100, None)  # the last 0.2 s, settled
    thrust_off = np.asarray(rec_off[1])[tail].mean(0)  # [F] total rotor thrust
    thrust_ge = np.asarray(rec_ge[1])[tail].mean(0)
    h = np.asarray(rec_ge[2])[tail].mean(0)  # [F, 4] rotor heights
    factor = 11.36859 * (0.023135 / (4 * h)) ** 2  # each rotor: T (1 + factor) carries weight / 4
    predicted = (weight[:, None] / 4 / (1 + factor)).sum(-1)
    assert np.allclose(thrust_off, weight, rtol=0.01)
    assert np.all(np.asarray(rec_ge[0])[tail, :, 2].std(0) < 0.002)  # steady
    assert np.all(h < 0.12) and np.all(factor.max(-1) < 0.15)  # near the ground (it rose a few cm), below the cap
    assert np.allclose(thrust_ge, predicted, rtol=0.005)
    assert np.all(thrust_ge < 0.975 * weight)  # a drop of more than 2.5 %


def test_rotor_heights_over_a_pad_and_over_ground():
    team = Team(SystemConfig(n_followers=2, aero=ON))
    m = team.mjx_model
    ts0 = team.init(m, jnp.zeros(team.hfield_shape), jnp.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.3]]), hover=jnp.array(True))
    pads = np.asarray(team.pad_pos(ts0.data))
    start = jnp.array([pads[0] + [0.0, 0.0, 0.1], [1.0, 1.0, 0.3]])
    ts = team.init(m, jnp.zeros(team.hfield_shape), start, hover=jnp.array(True))
    h = np.asarray(team.rotor_heights(m, ts.data))
    rotor_z = np.asarray(ts.data.site_xpos[team.index.follower_rotor_site])[..., 2]
    assert np.allclose(h[0], rotor_z[0] - pads[0, 2], atol=1e-5)  # over pad 0: its top is the surface
    assert np.allclose(h[1], rotor_z[1], atol=1e-5)  # flat ground at z = 0
    assert np.all(h[0] < 0.12) and np.all(h[1] > 0.3)
