"""The full team step in MJX: hover, velocity step, standing, levelling, batching, recompiles.

One Team and one jitted rollout chunk serve the whole module (compiles dominate CPU time).
"""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from morpholander_jax.sim import terrain
from morpholander_jax.system import SystemConfig, Team, quat_tilt

CHUNK = 250  # 0.5 s at 500 Hz
pytestmark = pytest.mark.timeout(900)


@pytest.fixture(scope="module")
def team():
    return Team(SystemConfig())


def _record(team):
    def rec(st):
        s = team.sensors(st.data)
        a = team.index.leader_qpos
        return dict(pos=s.pos, vel=s.vel, leader=st.data.qpos[a:a + 3],
                    tilt=quat_tilt(team.leader_quat(st.data)), x=st.level.x)
    return rec


@pytest.fixture(scope="module")
def sim(team):
    init = jax.jit(lambda model, h, fpos, hover: team.init(model, h, fpos, hover=hover))
    roll = jax.jit(lambda model, st, sp: team.rollout(model, st, sp, _record(team)))

    def run(heights, fpos, vel_sp, seconds, hover=True):
        model = team.with_terrain(team.mjx_model, heights)
        st = init(model, heights, fpos, jnp.asarray(hover))
        chunks, out = int(round(seconds * 500 / CHUNK)), []
        sp = jnp.broadcast_to(jnp.asarray(vel_sp, jnp.float32), (CHUNK, team.index.n_followers, 3))
        for _ in range(chunks):
            st, rec = roll(model, st, sp)
            out.append(jax.device_get(rec))
        return st, {k: np.concatenate([o[k] for o in out]) for k in out[0]}

    run.init, run.roll = init, roll
    return run


FLAT = jnp.zeros((64, 64))
HOVER = jnp.array([[1.0, 0.4, 0.6], [1.0, -0.4, 0.6]])


def _step_terrain():
    x, _ = terrain.grid(64, 64, 1.6, 1.6)
    return jnp.where(x > 0.0, 0.05, 0.0)  # 5 cm step under the leader's front side (legs 0, 3)


def test_hover_holds_position(sim):
    _, rec = sim(FLAT, HOVER, jnp.zeros(3), seconds=5.0)
    err = np.linalg.norm(rec["pos"] - np.asarray(HOVER)[None], axis=-1)
    print(f"hover: max position error over 5 s = {err.max() * 1000:.3f} mm")
    assert err.max() < 0.01
    assert np.isfinite(rec["pos"]).all()


def test_velocity_step_settles(sim):
    sp = jnp.array([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    _, rec = sim(FLAT, HOVER, sp, seconds=3.0)
    t = np.arange(rec["vel"].shape[0]) / 500.0
    settle = []
    for f, axis in ((0, 0), (1, 1)):
        v = rec["vel"][:, f, axis]
        outside = np.nonzero(np.abs(v - 0.5) > 0.025)[0]
        settle.append(t[outside[-1] + 1] if len(outside) else 0.0)
        assert np.abs(v[-250:] - 0.5).max() < 0.025
        assert np.abs(rec["pos"][:, f, 2] - 0.6).max() < 0.05  # altitude held while translating
    print(f"0.5 m/s velocity step: 5% settling time x {settle[0]:.3f} s, y {settle[1]:.3f} s")
    assert max(settle) < 2.0


def test_leader_stands_on_flat_ground(sim):
    _, rec = sim(FLAT, HOVER, jnp.zeros(3), seconds=5.5)
    settled = rec["leader"][250:]  # after the 5 mm touchdown of the first 0.5 s
    drift = np.linalg.norm(settled - settled[0], axis=-1)
    print(f"leader on flat ground, 5 s after touchdown: drift {drift.max() * 1000:.3f} mm, "
          f"tilt {np.degrees(rec['tilt'].max()):.3f} deg")
    assert drift.max() < 0.01
    assert np.degrees(rec["tilt"]).max() < 0.5
    assert (rec["x"] == 0).all()  # Algorithm 1 leaves a level, evenly loaded stance alone


def _levelling_run(sim):
    _, rec = sim(_step_terrain(), HOVER, jnp.zeros(3), seconds=8.0)
    return np.degrees(rec["tilt"]), rec["x"]


@pytest.fixture(scope="module")
def step_run(sim):
    return _levelling_run(sim)


def test_levelling_on_a_step(step_run):
    """5 cm step under the front side (legs 0, 3): levelled below 2 deg, front legs raised most."""
    tilt, x = step_run
    t = np.arange(tilt.shape[0]) / 500.0
    above = np.nonzero(tilt > 2.0)[0]
    levelled_at = t[above[-1] + 1] if len(above) < len(t) else np.inf
    print(f"5 cm step: tilt {tilt[400]:.2f} deg before levelling, {tilt[-1]:.2f} deg at 8 s, "
          f"below 2 deg from t = {levelled_at:.2f} s (decisions from 1.0 s); x = {x[-1]}")
    assert tilt[400] > 5.0  # the step really tilts the leader before levelling starts
    assert not np.any(x[:500] > 0)  # nothing before start_time = 1 s
    assert tilt[-500:].max() < 2.0
    assert min(x[-1, 0], x[-1, 3]) > max(x[-1, 1], x[-1, 2])


def test_mjx_matches_c_mujoco(team):
    """1 s passive rollout (servos hold the stance, rotors off) in C MuJoCo and jitted mjx.step."""
    mj = team.mj_model
    st = jax.jit(lambda m: team.init(m, FLAT, jnp.array([[1.0, 0.4, 0.0], [1.0, -0.4, 0.0]])))(team.mjx_model)
    data = mujoco.MjData(mj)
    data.qpos[:] = np.asarray(st.data.qpos)
    data.ctrl[:] = np.asarray(st.data.ctrl)
    mujoco.mj_forward(mj, data)
    step = jax.jit(lambda d: jax.lax.scan(lambda c, _: (mjx.step(team.mjx_model, c), None), d, None, length=CHUNK)[0])
    d = st.data
    for _ in range(2):
        d = step(d)
    for _ in range(2 * CHUNK):
        mujoco.mj_step(mj, data)
    a = team.index.leader_qpos
    lead = np.abs(np.asarray(d.qpos[a:a + 3]) - data.qpos[a:a + 3]).max()
    legs = np.abs(np.asarray(d.qpos[team.index.leg_qpos]) - data.qpos[team.index.leg_qpos]).max()
    fol = np.abs(np.asarray(d.qpos[team._fpos]) - data.qpos[team._fpos]).max()
    print(f"MJX vs C after 1 s: leader pos {lead * 1000:.3f} mm, leg joints {legs:.2e} rad, followers {fol * 1000:.3f} mm")
    assert lead < 1e-3 and legs < 1e-2 and fol < 1e-3


def test_step_compiles_once(sim):
    before = sim.roll._cache_size()
    for heights in (FLAT, _step_terrain()):
        sim(heights, HOVER, jnp.array([0.1, 0.0, 0.0]), seconds=0.5)
    assert sim.roll._cache_size() == before == 1


@pytest.fixture(scope="module")
def rough_rest(team):
    """4 worlds, each on its own rough terrain, every body resting on it for 0.5 s, vmapped: with
    the default contact limit and with all 72 contacts. Per scene: (final qpos [4, nq], the
    penetrating contacts per tick [4, CHUNK], contacts allocated), and the batched models."""
    full = Team(SystemConfig(max_contacts=0))
    heights = jax.vmap(team.terrain_heights)(jax.random.split(jax.random.PRNGKey(3), 4))
    ground = jnp.array([[1.5, 0.375, 0.0], [1.5, -0.375, 0.0]])  # followers resting on the terrain
    sp = jnp.zeros((CHUNK, 2, 3))

    def run(t):
        models, axes = t.with_terrains(t.mjx_model, heights)

        def one(m, h):
            st = t.init(m, h, ground)
            count = lambda s: jnp.sum(s.data._impl.contact.dist < 0)
            st, n = t.rollout(m, st, sp, count)
            return st.data.qpos, n
        q, n = jax.jit(jax.vmap(one, in_axes=(axes, 0)))(models, heights)
        return (q, n, mjx.make_data(t.mjx_model)._impl.contact.dist.shape[-1]), models

    limited, models = run(team)
    return limited, run(full)[0], models


def test_worlds_batch_with_distinct_terrains(team, rough_rest):
    (q, _, _), _, models = rough_rest
    assert len({row.tobytes() for row in np.asarray(models.hfield_data)}) == 4
    assert np.isfinite(np.asarray(q)).all()
    a = team.index.leader_qpos
    pose = np.asarray(q[:, a:a + 7]).round(4)  # [4, 7] leader position and orientation
    assert len({p.tobytes() for p in pose}) == 4  # each leader stands on its own ground


def test_contact_limit_keeps_every_penetrating_contact(team, rough_rest):
    """The default limit (24 of 72 contacts for 2 followers) only drops contacts that exert no
    force: with every body resting on rough terrain, the unlimited scene never has as many
    penetrating contacts as the limit, and both scenes end in the same state."""
    (q_lim, _, ncon_lim), (q_full, n_full, ncon_full), _ = rough_rest
    assert (ncon_lim, ncon_full) == (team.cfg.contact_limit, 72) == (24, 72)
    assert 8 <= int(n_full.max()) < team.cfg.contact_limit
    np.testing.assert_allclose(np.asarray(q_lim), np.asarray(q_full), atol=1e-4)
