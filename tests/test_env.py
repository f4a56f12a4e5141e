"""The landing environment: jit, shapes and finiteness per scenario, reward terms by hand,
per-world terrains, fresh resets and blow-up containment."""
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morpholander_jax.envs import EnvConfig, LandingEnv, RewardConfig, TaskConfig
from morpholander_jax.envs.scenarios import EVEN, RELOCATED, UNEVEN
from morpholander_jax.envs.rewards import RewardInputs, combine, reward_basis, reward_terms, weights_of
from morpholander_jax.envs.wrappers import randomization_fn, wrap_for_training

W = 4
MIX_W = 9


def _wrapped(scenario, stage="land", episode_s=0.2, worlds=W):
    cfg = EnvConfig(task=TaskConfig(scenario=scenario, stage=stage, episode_s=episode_s))
    env = LandingEnv(cfg)
    rand = functools.partial(randomization_fn(env), rng=jax.random.split(jax.random.PRNGKey(3), worlds))
    return env, wrap_for_training(env, episode_length=cfg.episode_steps, randomization_fn=rand), rand


@pytest.fixture(scope="module")
def mixed():
    """reset, step and refresh of the training-wrapped env, compiled once for the module: the
    scenario mix (every third of W = 9 worlds rough and `uneven`, the flat ones `even` or
    `relocated`), so one batch steps every scenario; 0.1 s episodes (5 env steps at 50 Hz)."""
    env, wenv, rand = _wrapped("mix", episode_s=0.1, worlds=MIX_W)
    return env, jax.jit(wenv.reset), jax.jit(wenv.step), jax.jit(wenv.refresh), rand


def _actions(key, n, env):
    return jax.random.uniform(key, (n, MIX_W, env.action_size), minval=-1, maxval=1)


@pytest.mark.timeout(900)
def test_every_scenario_steps_finite(mixed):
    """The mix draws every scenario in one batch: the rough worlds (every third) run `uneven`, the
    flat ones `even` (ground start 1.5 m out) or `relocated` (on the pads); all step finitely."""
    env, reset, step, _, rand = mixed
    F = env.n_followers
    s = reset(jax.random.split(jax.random.PRNGKey(1), MIX_W))  # its flat worlds draw both even and relocated
    scenario = np.asarray(s.info["scenario"])
    assert {EVEN, UNEVEN, RELOCATED} <= set(scenario.tolist())
    rough = np.abs(np.asarray(rand(env.sys)[0].hfield_data)).max(axis=1) > 0  # [W] per-world terrains
    assert rough.tolist() == [i % 3 == 1 for i in range(MIX_W)] and np.all((scenario == UNEVEN) == rough)
    np.testing.assert_array_equal(np.asarray(s.obs["privileged_state"])[:, -3:].argmax(axis=1), scenario)
    start = np.asarray(s.obs["state"]).reshape(MIX_W, F, 9)
    d = np.linalg.norm(start[..., :2], axis=-1)  # [W, F]
    assert np.all((d[scenario != RELOCATED] > 1.2) & (d[scenario != RELOCATED] < 1.9))  # on the ground, 1.5 m out
    assert np.all(d[scenario == RELOCATED] < 0.01)  # on the pads
    rows = []
    for a in _actions(jax.random.PRNGKey(0), 12, env):
        s = step(s, a)
        rows.append((s.obs["state"], s.reward, s.done))
    obs, rew, done = (np.stack([np.asarray(r[i]) for r in rows]) for i in range(3))
    assert obs.shape == (12, MIX_W, F * 9) and s.obs["privileged_state"].shape == (MIX_W, F * 15 + 6)
    assert rew.shape == (12, MIX_W) and done.shape == (12, MIX_W)
    for leaf in jax.tree.leaves((obs, rew, s.obs, s.pipeline_state.data.qpos)):
        assert np.all(np.isfinite(leaf))
    # 5 env steps per episode: every world ends at steps 5 and 10 and restarts fresh
    assert np.all(done[[4, 9]] == 1)
    assert int(s.info["tick"].max()) <= 2 * env.cfg.substeps


def test_finished_worlds_restart_from_the_refreshed_pool(mixed):
    """A finished world takes its pool entry; `refresh` draws a new pool (new starts), and the
    step itself resets nothing (no reset in the step's program beyond the pool pick)."""
    env, reset, step, refresh, _ = mixed
    a = jnp.zeros((MIX_W, env.action_size))
    s0 = reset(jax.random.split(jax.random.PRNGKey(1), MIX_W))
    pool = np.asarray(s0.info["fresh"]["obs"]["state"])
    s = s0
    for _ in range(5):
        s = step(s, a)
    assert np.all(np.asarray(s.done) == 1)  # every world's episode ended: it restarts from the pool
    np.testing.assert_array_equal(np.asarray(s.obs["state"]), pool)
    flat = np.asarray(s0.info["scenario"]) != UNEVEN  # where a world may draw another scenario
    assert not np.allclose(pool[flat], np.asarray(s0.obs["state"])[flat])  # the pool is not the first start
    s = refresh(s)
    new_pool = np.asarray(s.info["fresh"]["obs"]["state"])
    assert not np.allclose(new_pool, pool)
    for _ in range(5):
        s = step(s, a)
    np.testing.assert_array_equal(np.asarray(s.obs["state"]), new_pool)
    np.testing.assert_array_equal(np.asarray(s.info["scenario"]), np.asarray(s.info["fresh"]["info"]["scenario"]))


@pytest.mark.slow  # the hold stage also runs in test_train_run.py
@pytest.mark.timeout(900)
def test_hold_stage_starts_hovering_near_the_pads():
    env, wenv, _ = _wrapped("even", "hold")
    F = env.n_followers
    start = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(0), W)).obs["state"]
    assert np.all(np.linalg.norm(np.asarray(start).reshape(W, F, 9)[..., :3], axis=-1) < env.cfg.task.hold_radius + 0.01)


def test_reward_terms_by_hand():
    cfg = RewardConfig(distance=1.0, velocity=0.5, acceleration=0.1, effort=0.2, proximity=2.0, proximity_radius=0.05,
                       landed=10.0, crashed=50.0)
    delta = jnp.array([[0.3, 0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 4.0],
                       [0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    action = jnp.array([[0.6, 0.8, 0.0], [0.0, 0.0, -0.5]])
    terms = reward_terms(cfg, RewardInputs(delta, action, jnp.array([0.0, 1.0]), jnp.array(0.0), jnp.array(0.0), jnp.array(7.0)))
    np.testing.assert_allclose(terms["distance"], -(0.5 + 0.03), rtol=1e-6)
    np.testing.assert_allclose(terms["velocity"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(terms["acceleration"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(terms["effort"], -0.2 * 1.5, rtol=1e-6)
    np.testing.assert_allclose(terms["proximity"], 2.0)  # only the second is within 5 cm
    np.testing.assert_allclose(terms["landed"], 10.0)
    np.testing.assert_allclose(terms["crashed"], 0.0)
    crash = reward_terms(cfg, RewardInputs(delta, action, jnp.zeros(2), jnp.array(1.0), jnp.array(0.0), jnp.array(7.0)))
    np.testing.assert_allclose(crash["crashed"], -50.0 - 7 * (0.5 + 0.03), rtol=1e-6)  # as if frozen 7 steps
    done = reward_terms(cfg, RewardInputs(delta, action, jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0), jnp.array(7.0)))
    np.testing.assert_allclose(done["landed"], 10.0 + 7 * 2.0 * 2, rtol=1e-6)  # the proximity bonus for the 7 steps left
    at_rest = dataclasses.replace(cfg, finish_at_rest=True)
    done = reward_terms(at_rest, RewardInputs(delta, action, jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0), jnp.array(7.0)))
    # the 7 steps left at rest where each landed: the first 50 cm off (no proximity bonus), the second 3 cm
    np.testing.assert_allclose(done["landed"], 10.0 + 7 * (-0.5 + 2.0 - 0.03), rtol=1e-6)



def test_reward_basis_recombines_to_any_weights():
    """The sweep's batched reward weights: sum_k w_k basis_k equals the reward computed with w."""
    for finish_at_rest in (False, True):
        _recombines(RewardConfig(finish_at_rest=finish_at_rest),
                    RewardConfig(distance=2.0, velocity=0.05, acceleration=0.3, effort=0.0, proximity=3.0, landed=1.0, crashed=7.0,
                                 finish_at_rest=finish_at_rest))


def _recombines(cfg, other):
    delta = jnp.array([[0.3, 0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 4.0],
                       [0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    action = jnp.array([[0.6, 0.8, 0.0], [0.0, 0.0, -0.5]])
    for args in [(jnp.array([0.0, 1.0]), jnp.array(0.0), jnp.array(0.0)),
                 (jnp.zeros(2), jnp.array(1.0), jnp.array(0.0)), (jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0))]:
        x = RewardInputs(delta, action, *args, jnp.array(7.0))
        basis = reward_basis(cfg, x)
        want = sum(reward_terms(other, x).values())
        np.testing.assert_allclose(combine(weights_of(other), basis), want, rtol=1e-6)
        np.testing.assert_allclose(combine(weights_of(cfg), basis),
                                   sum(reward_terms(cfg, x).values()), rtol=1e-6)

def test_worlds_get_distinct_terrains_masses_and_lags():
    env = LandingEnv(EnvConfig(task=TaskConfig(scenario="uneven")))
    models, axes = randomization_fn(env)(env.sys, jax.random.split(jax.random.PRNGKey(0), 3))
    hf = np.asarray(models.hfield_data)
    assert hf.shape[0] == 3 and not np.allclose(hf[0], hf[1]) and not np.allclose(hf[1], hf[2])
    ix = env.team.index
    mass = np.asarray(models.body_mass)[:, ix.follower_body]
    assert np.all(np.abs(mass / 0.027 - 1) <= 0.1 + 1e-6) and np.unique(mass).size == mass.size
    tau = np.asarray(models.actuator_dynprm)[:, ix.follower_act, 0]
    assert np.all(np.abs(tau / 0.03 - 1) <= 0.2 + 1e-6)
    assert axes.hfield_data == 0 and axes.body_mass == 0 and jax.tree.leaves(axes) == [0, 0, 0]
    even = LandingEnv(EnvConfig())
    flat, _ = randomization_fn(even)(even.sys, jax.random.split(jax.random.PRNGKey(0), 2))
    assert np.all(np.asarray(flat.hfield_data) == 0)


@pytest.mark.timeout(900)
def test_blowup_ends_episode_and_stays_contained(mixed):
    """A NaN velocity in one world ends that world's episode with reward 0 and restarts it from
    its pool entry; the other worlds step on untouched, and nothing non-finite leaves the step."""
    env, reset, step, _, _ = mixed
    s = reset(jax.random.split(jax.random.PRNGKey(1), MIX_W))
    data = s.pipeline_state.data
    bad = s.replace(pipeline_state=s.pipeline_state.replace(data=data.replace(qvel=data.qvel.at[0, 0].set(jnp.nan))))
    a = jnp.zeros((MIX_W, env.action_size))
    out, good = step(bad, a), step(s, a)
    blowup, done = np.asarray(out.metrics["blowup"]), np.asarray(out.done)
    assert blowup[0] == 1.0 and done[0] == 1.0 and float(out.reward[0]) == 0.0
    assert np.all(blowup[1:] == 0.0) and np.all(done[1:] == 0.0)
    np.testing.assert_array_equal(np.asarray(out.reward[1:]), np.asarray(good.reward[1:]))
    after = (out.obs, out.pipeline_state.data.qpos, out.pipeline_state.data.qvel)
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(after))
    np.testing.assert_array_equal(np.asarray(out.obs["state"][0]), np.asarray(s.info["fresh"]["obs"]["state"][0]))


@pytest.mark.slow  # 1 min; test_eval_lands_and_writes_everything lands a guidance law end to end by default
@pytest.mark.timeout(900)
def test_scripted_guidance_lands_and_is_counted():
    """A hand-written guidance law on the noisy Delta s (climb when far, then P-control onto the
    pad) lands both followers in `even`: landing detection, success and error metrics work. The
    paths cross; the law keeps the followers apart from Delta s alone (the one heading to -y
    climbs 10 cm higher than the one heading to +y), since a collision is a crash."""
    env, wenv, _ = _wrapped("even", episode_s=8.0)
    F = env.n_followers

    def guide(obs):
        d = obs.reshape(W, F, 9)[..., :3]
        far = jnp.linalg.norm(d[..., :2], axis=-1, keepdims=True) > 0.15
        climb = jnp.where(far, 0.25 - 0.05 * jnp.sign(d[..., 1:2]), 0.0)
        cmd = jnp.concatenate([1.5 * d[..., :2], 1.5 * (d[..., 2:] + climb)], axis=-1)
        return jnp.clip(cmd, -1.0, 1.0).reshape(W, F * 3)

    def run(key):
        def body(s, _):
            s = wenv.step(s, guide(s.obs["state"]))
            return s, (s.done, s.metrics["success"], s.metrics["landing_error_cm"], s.metrics["crash"])
        return jax.lax.scan(body, wenv.reset(jax.random.split(key, W)), None, length=env.cfg.episode_steps)[1]

    done, success, err, crash = (np.asarray(x) for x in jax.jit(run)(jax.random.PRNGKey(0)))
    first = done.argmax(axis=0)
    w = np.arange(W)
    assert np.all(done.any(axis=0)) and np.all(first < env.cfg.episode_steps - 1)  # ended by landing
    assert np.all(success[first, w] == 1) and np.all(crash[first, w] == 0)
    assert np.all(err[first, w] < 5.0)
