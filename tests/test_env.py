"""The landing environment: jit, shapes and finiteness per scenario, reward terms by hand,
per-world terrains, fresh resets and blow-up containment."""
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morpholander_jax.envs import EnvConfig, LandingEnv, RewardConfig, TaskConfig
from morpholander_jax.envs.rewards import combine, reward_basis, reward_terms, weights_of
from morpholander_jax.envs.wrappers import randomization_fn, wrap_for_training

W = 4


def _wrapped(scenario, stage="land", episode_s=0.2):
    cfg = EnvConfig(task=TaskConfig(scenario=scenario, stage=stage, episode_s=episode_s))
    env = LandingEnv(cfg)
    rand = functools.partial(randomization_fn(env), rng=jax.random.split(jax.random.PRNGKey(3), W))
    return env, wrap_for_training(env, episode_length=cfg.episode_steps, randomization_fn=rand)


@pytest.mark.timeout(900)
@pytest.mark.parametrize("scenario, stage", [("even", "land"), ("uneven", "land"), ("relocated", "land"),
                                             # the hold stage also runs in test_ppo_reward_rises
                                             pytest.param("even", "hold", marks=pytest.mark.slow)])
def test_scenario_steps_finite(scenario, stage):
    env, wenv = _wrapped(scenario, stage)
    F = env.n_followers

    def rollout(key):
        st = wenv.reset(jax.random.split(key, W))
        acts = jax.random.uniform(key, (12, W, env.action_size), minval=-1, maxval=1)
        def body(s, a):
            s = wenv.step(s, a)
            return s, (s.obs["state"], s.reward, s.done)

        return st.obs["state"], jax.lax.scan(body, st, acts)

    start, (final, (obs, rew, done)) = jax.jit(rollout)(jax.random.PRNGKey(0))
    assert obs.shape == (12, W, F * 9) and final.obs["privileged_state"].shape == (W, F * 15 + 6)
    assert rew.shape == (12, W) and done.shape == (12, W)
    for leaf in jax.tree.leaves((obs, rew, final.obs, final.pipeline_state.data.qpos)):
        assert np.all(np.isfinite(leaf))
    # episode_s = 0.2 s at 50 Hz: every world ends at step 10 and restarts fresh
    assert np.all(np.asarray(done)[9] == 1)
    assert int(final.info["tick"].max()) <= 2 * env.cfg.substeps
    if stage == "hold":  # starts hovering near the point hover_height above the pad
        assert np.all(np.linalg.norm(np.asarray(start).reshape(W, F, 9)[..., :3], axis=-1) < env.cfg.task.hold_radius + 0.01)
    elif scenario != "relocated":  # starts on the ground about 1.5 m from the pads
        d = np.linalg.norm(np.asarray(start).reshape(W, F, 9)[..., :2], axis=-1)
        assert np.all((d > 1.2) & (d < 1.9))


def test_reward_terms_by_hand():
    cfg = RewardConfig(distance=1.0, alpha=0.5, beta=0.1, gamma=0.2, xi=2.0, xi_radius=0.05, landed=10.0, crashed=50.0)
    delta = jnp.array([[0.3, 0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 4.0],
                       [0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    action = jnp.array([[0.6, 0.8, 0.0], [0.0, 0.0, -0.5]])
    terms = reward_terms(cfg, delta, action, jnp.array([0.0, 1.0]), jnp.array(0.0), jnp.array(0.0), jnp.array(7.0))
    np.testing.assert_allclose(terms["distance"], -(0.5 + 0.03), rtol=1e-6)
    np.testing.assert_allclose(terms["velocity"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(terms["acceleration"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(terms["effort"], -0.2 * 1.5, rtol=1e-6)
    np.testing.assert_allclose(terms["proximity"], 2.0)  # only the second is within 5 cm
    np.testing.assert_allclose(terms["landed"], 10.0)
    np.testing.assert_allclose(terms["crashed"], 0.0)
    crash = reward_terms(cfg, delta, action, jnp.zeros(2), jnp.array(1.0), jnp.array(0.0), jnp.array(7.0))
    np.testing.assert_allclose(crash["crashed"], -50.0 - 7 * (0.5 + 0.03), rtol=1e-6)  # as if frozen 7 steps
    done = reward_terms(cfg, delta, action, jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0), jnp.array(7.0))
    np.testing.assert_allclose(done["landed"], 10.0 + 7 * 2.0 * 2, rtol=1e-6)  # xi for the 7 steps left
    at_rest = dataclasses.replace(cfg, finish_at_rest=True)
    done = reward_terms(at_rest, delta, action, jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0), jnp.array(7.0))
    # the 7 steps left at rest where each landed: the first 50 cm off (no xi), the second 3 cm
    np.testing.assert_allclose(done["landed"], 10.0 + 7 * (-0.5 + 2.0 - 0.03), rtol=1e-6)



def test_reward_basis_recombines_to_any_weights():
    """The sweep's batched reward weights: sum_k w_k basis_k equals the reward computed with w."""
    for finish_at_rest in (False, True):
        _recombines(RewardConfig(finish_at_rest=finish_at_rest),
                    RewardConfig(distance=2.0, alpha=0.05, beta=0.3, gamma=0.0, xi=3.0, landed=1.0, crashed=7.0,
                                 finish_at_rest=finish_at_rest))


def _recombines(cfg, other):
    delta = jnp.array([[0.3, 0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 4.0],
                       [0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    action = jnp.array([[0.6, 0.8, 0.0], [0.0, 0.0, -0.5]])
    for args in [(jnp.array([0.0, 1.0]), jnp.array(0.0), jnp.array(0.0)),
                 (jnp.zeros(2), jnp.array(1.0), jnp.array(0.0)), (jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0))]:
        basis = reward_basis(cfg, delta, action, *args, jnp.array(7.0))
        want = sum(reward_terms(other, delta, action, *args, jnp.array(7.0)).values())
        np.testing.assert_allclose(combine(weights_of(other), basis), want, rtol=1e-6)
        np.testing.assert_allclose(combine(weights_of(cfg), basis),
                                   sum(reward_terms(cfg, delta, action, *args, jnp.array(7.0)).values()), rtol=1e-6)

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
def test_blowup_ends_episode_and_stays_contained():
    env = LandingEnv(EnvConfig(task=TaskConfig(episode_s=1.0)))
    st = jax.jit(env.reset)(jax.random.PRNGKey(0))
    bad = st.replace(pipeline_state=st.pipeline_state.replace(
        data=st.pipeline_state.data.replace(qvel=st.pipeline_state.data.qvel.at[0].set(jnp.nan))))
    step = jax.jit(env.step)
    out = step(bad, jnp.zeros(env.action_size))
    assert float(out.done) == 1.0 and float(out.metrics["blowup"]) == 1.0 and float(out.reward) == 0.0
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(out.obs))
    good = step(st, jnp.zeros(env.action_size))
    assert float(good.done) == 0.0 and float(good.metrics["blowup"]) == 0.0


@pytest.mark.slow  # 1 min; test_eval_lands_and_writes_everything lands a guidance law end to end by default
@pytest.mark.timeout(900)
def test_scripted_guidance_lands_and_is_counted():
    """A hand-written guidance law on the noisy Delta s (climb when far, then P-control onto the
    pad) lands both followers in `even`: landing detection, success and error metrics work."""
    env, wenv = _wrapped("even", episode_s=8.0)
    F = env.n_followers

    def guide(obs):
        d = obs.reshape(W, F, 9)[..., :3]
        far = jnp.linalg.norm(d[..., :2], axis=-1, keepdims=True) > 0.15
        cmd = jnp.concatenate([1.5 * d[..., :2], 1.5 * (d[..., 2:] + jnp.where(far, 0.25, 0.0))], axis=-1)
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
