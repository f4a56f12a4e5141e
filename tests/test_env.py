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
from morpholander_jax.envs.rewards import RewardInputs, approach_distance, raw_terms, reward_terms, weights_of
from morpholander_jax.envs.randomization import randomization_fn
from morpholander_jax.envs.wrappers import wrap_for_training

W = 4
MIX_W = 9


def _wrapped(scenario, stage="land", episode_s=0.2, worlds=W):
    # every episode starts as in evaluation (on the ground): tests/test_scenarios.py checks air starts
    cfg = EnvConfig(task=TaskConfig(scenario=scenario, stage=stage, episode_s=episode_s, air_start_fraction=0.0))
    env = LandingEnv(cfg)
    rand = functools.partial(randomization_fn(env), rng=jax.random.split(jax.random.PRNGKey(3), worlds))
    return env, wrap_for_training(env, episode_length=cfg.episode_steps, randomization_fn=rand), rand


def _weights(cfg: RewardConfig) -> dict:
    return {k: jnp.float32(v) for k, v in weights_of(cfg).items()}


@pytest.fixture(scope="module")
def mixed():
    """reset, step and refresh of the training-wrapped env, compiled once for the module: the
    scenario mix (every third of W = 9 worlds rough and `uneven`, the flat ones `even` or
    `relocated`), so one batch steps every scenario; 0.1 s episodes (5 env steps at 50 Hz).
    The step takes the reward weights as an argument (`weighted_step`), as a sweep member's
    traced weights; `step` is it with the config's weights."""
    env, wenv, rand = _wrapped("mix", episode_s=0.1, worlds=MIX_W)
    rewrap = functools.partial(wrap_for_training, episode_length=env.cfg.episode_steps, randomization_fn=rand)
    weighted_step = jax.jit(lambda w, s, a: rewrap(env.with_reward_weights(w)).step(s, a))
    step = functools.partial(weighted_step, _weights(env.cfg.reward))
    env.weighted_step = weighted_step
    return env, jax.jit(wenv.reset), step, jax.jit(wenv.refresh), rand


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


def test_time_limit_is_a_truncation_and_a_crash_is_not(mixed):
    """brax bootstraps the value at a truncation: the time limit sets `truncation` 1 (the env
    itself does not end the episode on time), a crash ends it with `truncation` 0."""
    env, reset, step, _, _ = mixed
    s = reset(jax.random.split(jax.random.PRNGKey(1), MIX_W))
    a = jnp.zeros((MIX_W, env.action_size))
    for _ in range(4):
        s = step(s, a)
        assert np.all(np.asarray(s.done) == 0) and np.all(np.asarray(s.info["truncation"]) == 0)
    # world 0: follower 0 put under the leader's base for the last step (a crash)
    data = s.pipeline_state.data
    g = env.team.index.base_geom
    q = env.team.index.follower_qpos[0]
    under = data.geom_xpos[0, g] - jnp.array([0.0, 0.0, 0.05])
    s = s.replace(pipeline_state=s.pipeline_state.replace(data=data.replace(qpos=data.qpos.at[0, q:q + 3].set(under))))
    s = step(s, a)
    done, trunc, crash = (np.asarray(x) for x in (s.done, s.info["truncation"], s.metrics["crash"]))
    assert done[0] == 1 and trunc[0] == 0 and crash[0] == 1
    assert np.all(done[1:] == 1) and np.all(trunc[1:] == 1) and np.all(crash[1:] == 0)


def test_logged_terms_sum_to_the_reward_under_any_weights(mixed):
    """One route for the weights: under a sweep member's (traced) weights the step's reward and
    its logged `reward/<term>` use the same weights, and the terms sum to the reward."""
    env, reset, _, _, _ = mixed
    s = reset(jax.random.split(jax.random.PRNGKey(2), MIX_W))
    other = RewardConfig(distance=2.0, velocity=0.3, acceleration=0.1, effort=0.5, proximity=3.0, approach=0.25,
                         precision=7.0, separation=0.5, landed=1.0, centred=4.0, crashed=9.0)
    a = jax.random.uniform(jax.random.PRNGKey(4), (MIX_W, env.action_size), minval=-1, maxval=1)
    rows = {}
    for name, cfg in (("default", env.cfg.reward), ("other", other)):
        out = env.weighted_step(_weights(cfg), s, a)
        terms = {k[len("reward/"):]: np.asarray(v) for k, v in out.metrics.items() if k.startswith("reward/")}
        np.testing.assert_allclose(sum(terms.values()), np.asarray(out.reward), rtol=1e-5, atol=1e-6)
        rows[name] = terms
    for k in ("distance", "velocity", "effort", "approach"):  # every world pays these each step
        ratio = getattr(other, k) / getattr(env.cfg.reward, k) if getattr(env.cfg.reward, k) else None
        if ratio is not None:
            np.testing.assert_allclose(rows["other"][k], ratio * rows["default"][k], rtol=1e-5, atol=1e-6)
        else:
            assert np.all(rows["default"][k] == 0) and np.any(rows["other"][k] != 0)


def test_motors_are_off_from_touchdown(mixed):
    """From its touchdown (the first step resting on its pad) a follower gets no rotor thrust for
    the rest of the episode (it stays on its pad, not flown off it again), whatever the policy
    asks."""
    env, reset, step, _, _ = mixed
    s = reset(jax.random.split(jax.random.PRNGKey(1), MIX_W))
    s.info["down"] = s.info["down"].at[:, 0].set(True)
    s = step(s, jnp.ones((MIX_W, env.action_size)))
    ctrl = np.asarray(s.pipeline_state.data.ctrl)[:, env.team.index.follower_act]  # [W, F, 4]
    assert np.all(ctrl[:, 0] == 0.0) and np.all(ctrl[:, 1] > 0.0)
    np.testing.assert_allclose(np.asarray(s.metrics["reward/effort"]),  # the other follower's only
                               -env.cfg.reward.effort * np.sqrt(3.0) * env.cfg.task.action_max, rtol=1e-6)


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


def _inputs(**kw):
    """Two followers: one 50 cm off horizontally (0.3, 0.4), 2 cm nearer than before the step,
    moving at 1 m/s relative to the pad; one 3 cm below its landing point, not moving."""
    x = dict(delta=jnp.array([[0.3, 0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0, 4.0],
                              [0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]),
             prev_delta=jnp.array([[0.312, 0.416, 0.0], [0.0, 0.0, 0.03]]), action=jnp.array([[0.6, 0.8, 0.0], [0.0, 0.0, -0.5]]),
             pos=jnp.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5]]), flying=jnp.ones(2), landed_now=jnp.zeros(2),
             crashed=jnp.array(0.0), dt=0.02, hover=jnp.array(0.0))
    x.update(kw)
    return RewardInputs(**x)


def test_reward_terms_by_hand():
    cfg = RewardConfig(distance=1.0, velocity=0.5, acceleration=0.1, effort=0.2, proximity=2.0, proximity_radius=0.05,
                       approach=3.0, below_scale=1.0, approach_speed=10.0, precision=4.0, precision_radius=0.01,
                       tracking=1.5, tracking_radius=0.1, separation=2.0, separation_radius=0.2, landed=10.0,
                       centred=30.0, centred_radius=0.02, pinpoint=8.0, pinpoint_radius=0.01,
                       crashed=50.0)
    terms = reward_terms(weights_of(cfg), cfg, _inputs())
    np.testing.assert_allclose(terms["distance"], -(0.5 + 0.03), rtol=1e-6)
    np.testing.assert_allclose(terms["velocity"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(terms["acceleration"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(terms["effort"], -0.2 * 1.5, rtol=1e-6)
    np.testing.assert_allclose(terms["proximity"], 2.0)  # only the second is within 5 cm
    np.testing.assert_allclose(terms["approach"], 3.0 * 0.02 / 0.02, rtol=1e-5)  # 2 cm closer in 20 ms: 1 m/s
    capped = reward_terms(weights_of(cfg), dataclasses.replace(cfg, approach_speed=0.4), _inputs())
    np.testing.assert_allclose(capped["approach"], 3.0 * 0.4, rtol=1e-5)  # 1 m/s pays as 0.4 m/s
    # approach_time 2 s: the first follower, 52 cm off before the step, is paid up to 0.26 m/s of
    # its 1 m/s; the second (3 cm, not closing) still earns 0
    timed = reward_terms(weights_of(cfg), dataclasses.replace(cfg, approach_time=2.0), _inputs())
    np.testing.assert_allclose(timed["approach"], 3.0 * 0.52 / 2.0, rtol=1e-5)
    # 0.4 s from 52 cm allows 1.3 m/s: the 1 m/s is paid whole
    loose = reward_terms(weights_of(cfg), dataclasses.replace(cfg, approach_time=0.4), _inputs())
    np.testing.assert_allclose(loose["approach"], 3.0 * 1.0, rtol=1e-5)
    np.testing.assert_allclose(terms["precision"], 4.0 * (np.exp(-50.0) + np.exp(-3.0)), rtol=1e-6)
    # tracking pays only while the target is the hover point: e_d 0.5 m and 3 cm at a 10 cm radius
    assert float(terms["tracking"]) == 0.0
    hovering = reward_terms(weights_of(cfg), cfg, _inputs(hover=jnp.array(1.0)))
    np.testing.assert_allclose(hovering["tracking"], 1.5 * (np.exp(-5.0) + np.exp(-0.3)), rtol=1e-6)
    assert float(terms["landed"]) == 0.0 and float(terms["centred"]) == 0.0 and float(terms["crashed"]) == 0.0
    assert float(terms["pinpoint"]) == 0.0
    assert float(terms["separation"]) == 0.0  # 1 m apart, beyond separation_radius
    # 15 cm apart: each pays 1 - 0.15 / 0.2 = 0.25; the one down on its pad (not flying) pays none
    close = _inputs(pos=jnp.array([[0.0, 0.0, 0.5], [0.09, 0.12, 0.5]]))
    np.testing.assert_allclose(reward_terms(weights_of(cfg), cfg, close)["separation"], -2.0 * 2 * 0.25, rtol=1e-5)
    close = close._replace(flying=jnp.array([1.0, 0.0]))
    np.testing.assert_allclose(reward_terms(weights_of(cfg), cfg, close)["separation"], -2.0 * 0.25, rtol=1e-5)
    # the second follower lands with no horizontal offset: landed 10 and centred 30 x (1 - 0)
    landing = reward_terms(weights_of(cfg), cfg, _inputs(landed_now=jnp.array([0.0, 1.0])))
    np.testing.assert_allclose([landing["landed"], landing["centred"], landing["pinpoint"]], [10.0, 30.0, 8.0], rtol=1e-6)
    # the first, 50 cm off horizontally (beyond centred_radius 2 cm), gets landed only
    off = reward_terms(weights_of(cfg), cfg, _inputs(landed_now=jnp.array([1.0, 0.0])))
    np.testing.assert_allclose([off["landed"], off["centred"]], [10.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(off["pinpoint"], 8.0 * np.exp(-50.0), rtol=1e-6, atol=1e-12)
    # 5 mm off: centred 30 x (1 - 0.005 / 0.02)
    near = _inputs(delta=jnp.zeros((2, 9)).at[1, 0].set(0.005), landed_now=jnp.array([0.0, 1.0]))
    np.testing.assert_allclose(reward_terms(weights_of(cfg), cfg, near)["centred"], 30.0 * 0.75, rtol=1e-6)
    # and pinpoint 8 x exp(-0.005 / 0.01): half a centimetre costs 39 % of it
    np.testing.assert_allclose(reward_terms(weights_of(cfg), cfg, near)["pinpoint"], 8.0 * np.exp(-0.5), rtol=1e-6)
    crash = reward_terms(weights_of(cfg), cfg, _inputs(crashed=jnp.array(1.0)))
    np.testing.assert_allclose(crash["crashed"], -50.0)  # once, whatever the distance or the time left
    # a follower down on its pad (motors off) earns no per-step term
    landed = reward_terms(weights_of(cfg), cfg, _inputs(flying=jnp.array([1.0, 0.0])))
    np.testing.assert_allclose(landed["proximity"], 0.0)
    np.testing.assert_allclose(landed["distance"], -0.5, rtol=1e-6)
    np.testing.assert_allclose(landed["effort"], -0.2 * 1.0, rtol=1e-6)


def test_approach_sums_to_the_distance_covered():
    """Uncapped, the approach term is the difference of the potential -e_d / dt: over any path its
    sum is (first distance - last distance) / dt, however long the path took."""
    cfg = RewardConfig(approach_speed=1e3, below_scale=1.0)  # the path below moves up to 27.5 m/s
    path = np.array([1.5, 1.4, 1.45, 0.9, 0.5, 0.52, 0.2, 0.05])  # e_d of one follower along an episode
    total = 0.0
    for before, after in zip(path[:-1], path[1:]):
        x = _inputs(delta=jnp.zeros((1, 9)).at[0, 0].set(after), prev_delta=jnp.array([[before, 0.0, 0.0]]),
                    action=jnp.zeros((1, 3)), pos=jnp.zeros((1, 3)), flying=jnp.ones(1), landed_now=jnp.zeros(1))
        total += float(raw_terms(cfg, x)["approach"])
    np.testing.assert_allclose(total, (1.5 - 0.05) / 0.02, rtol=1e-5)
    # below_scale: a height below the landing point (delta z > 0) counts that many times
    below = approach_distance(RewardConfig(below_scale=3.0), jnp.array([[0.3, 0.0, 0.4], [0.3, 0.0, -0.4]]))
    np.testing.assert_allclose(below, [np.hypot(0.3, 1.2), 0.5], rtol=1e-6)


def test_split_approach_pays_lining_up_during_a_descent():
    """0.3 m above its landing point and 7 cm off, a follower descends 1 cm and closes 1 cm
    sideways in 20 ms. One Euclidean e_w shortens by 11.9 mm (0.596 m/s), past the cap on
    descending alone; split, each distance closes at 0.5 m/s and each is capped on its own."""
    x = _inputs(delta=jnp.zeros((1, 9)).at[0, 0].set(0.06).at[0, 2].set(-0.29), prev_delta=jnp.array([[0.07, 0.0, -0.30]]),
                action=jnp.zeros((1, 3)), pos=jnp.zeros((1, 3)), flying=jnp.ones(1), landed_now=jnp.zeros(1))
    one = RewardConfig(approach_speed=10.0)
    np.testing.assert_allclose(raw_terms(one, x)["approach"], (np.hypot(0.07, 0.3) - np.hypot(0.06, 0.29)) / 0.02, rtol=1e-5)
    np.testing.assert_allclose(raw_terms(dataclasses.replace(one, approach_speed=0.4), x)["approach"], 0.4, rtol=1e-6)
    split = RewardConfig(approach_speed=10.0, approach_split=True)
    np.testing.assert_allclose(raw_terms(split, x)["approach"], 0.5 + 0.5, rtol=1e-5)
    np.testing.assert_allclose(raw_terms(dataclasses.replace(split, approach_speed=0.4), x)["approach"], 0.8, rtol=1e-5)
    # sideways alone at 0.3 m up pays 0.5 m/s split, 0.5 * 0.07 / 0.308 of it as one e_w
    side = x._replace(delta=x.delta.at[0, 2].set(-0.30))
    np.testing.assert_allclose(raw_terms(split, side)["approach"], 0.5, rtol=1e-5)
    np.testing.assert_allclose(raw_terms(one, side)["approach"], (np.hypot(0.07, 0.3) - np.hypot(0.06, 0.3)) / 0.02, rtol=1e-4)
    # below the landing point the height counts below_scale (3) times: rising 1 cm from 3 cm below pays 1.5 m/s
    below = x._replace(delta=jnp.zeros((1, 9)).at[0, 2].set(0.02), prev_delta=jnp.array([[0.0, 0.0, 0.03]]))
    np.testing.assert_allclose(raw_terms(split, below)["approach"], 3 * 0.01 / 0.02, rtol=1e-5)
    # uncapped, its episode sum is still fixed by where the follower starts and ends
    path = [(0.5, 0.2), (0.4, 0.25), (0.1, -0.1), (0.05, 0.0), (0.01, 0.01)]  # (horizontal, delta z) along an episode
    free = dataclasses.replace(split, approach_speed=1e3)  # the path moves up to 17.5 m/s
    total = sum(float(raw_terms(free, x._replace(delta=jnp.zeros((1, 9)).at[0, 0].set(h1).at[0, 2].set(z1),
                                                  prev_delta=jnp.array([[h0, 0.0, z0]])))["approach"])
                for (h0, z0), (h1, z1) in zip(path[:-1], path[1:]))
    np.testing.assert_allclose(total, ((0.5 - 0.01) + (3 * 0.2 - 3 * 0.01)) / 0.02, rtol=1e-5)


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
    assert blowup[0] == 1.0 and done[0] == 1.0 and float(out.reward[0]) == 0.0 and float(out.info["truncation"][0]) == 0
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
