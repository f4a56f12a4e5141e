"""Training pieces without a training run: the shared team policy, the plan, checkpoint
selection (best and latest), the evaluation's landing score, config round trips and the CLI's
bad-input errors."""
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training import types
from brax.training.acme import running_statistics

from morpholander_jax.config import ConfigError, from_dict, override, to_dict, validate
from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.train import curriculum
from morpholander_jax.train.checkpoint import Checkpoints, parse_selection, rank
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.eval_summary import landing_score_cm, summarize
from morpholander_jax.train.networks import (branches_as_one_mlp, make_team_networks, mirror_signs, policy_branches,
                                             pooled_normalizer, symmetry_group, turn_matrices)
from morpholander_jax.train.plan import eval_steps, plan, total_env_steps
from morpholander_jax.train.ppo import adaptive_kl, linear_decay, moving_average


def _networks(F=2):
    obs_size = {"state": (F * 9,), "privileged_state": (F * 15 + 2,)}
    return make_team_networks(F, (16, 16), (16,))(obs_size, F * 3, running_statistics.normalize), obs_size


def test_policy_is_shared_across_followers():
    net, obs_size = _networks(2)
    params = net.policy_network.init(jax.random.PRNGKey(0))
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    a, b = jax.random.normal(jax.random.PRNGKey(1), (2, 9))
    obs = lambda x, y: {"state": jnp.concatenate([x, y])[None], "privileged_state": jnp.zeros((1, 32))}  # noqa: E731
    out_ab = net.policy_network.apply(stats, params, obs(a, b))[0]
    out_ba = net.policy_network.apply(stats, params, obs(b, a))[0]
    loc_ab, loc_ba = out_ab[:6].reshape(2, 3), out_ba[:6].reshape(2, 3)
    np.testing.assert_allclose(loc_ab[0], loc_ba[1], rtol=1e-6)
    np.testing.assert_allclose(loc_ab[1], loc_ba[0], rtol=1e-6)
    np.testing.assert_allclose(out_ab[6:].reshape(2, 3)[0], out_ba[6:].reshape(2, 3)[1], rtol=1e-6)
    # one follower's output does not depend on the other's observation
    out_ac = net.policy_network.apply(stats, params, obs(a, 3 * b))[0]
    np.testing.assert_allclose(out_ab[:3], out_ac[:3], rtol=1e-6)


@pytest.mark.parametrize("init_scale, noise_scale", [(1.0, 1.0), (0.01, 0.5)])
def test_untrained_policy_action_statistics(init_scale, noise_scale):
    """At initialisation, over 4096 random Delta s: brax's default (scales 1) gives set-points
    spread over the range, the shrunk output layer (0.01) a mean set-point near 0 (a hover where
    the follower is) with the std brax's tanh-Normal gives a raw output of 0: softplus(0) x
    noise_scale."""
    F = 2
    obs_size = {"state": (F * 9,), "privileged_state": (F * 15 + 6,)}
    net = make_team_networks(F, (64, 64), (16,), noise_scale=noise_scale, init_scale=init_scale)(
        obs_size, F * 3, running_statistics.normalize)
    params = net.policy_network.init(jax.random.PRNGKey(0))
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    obs = {"state": jax.random.normal(jax.random.PRNGKey(1), (2048, F * 9)),
           "privileged_state": jnp.zeros((2048, F * 15 + 6))}
    out = net.policy_network.apply(stats, params, obs)
    dist = net.parametric_action_distribution
    mean = np.asarray(jnp.tanh(out[:, :F * 3]))  # the deterministic set-point / action_max
    std = np.asarray(dist.create_dist(out).scale)  # before the tanh
    if init_scale == 1.0:
        assert np.abs(mean).mean() > 0.1 and std.std() > 0.01
    else:
        assert np.abs(mean).mean() < 0.01 and np.abs(mean).max() < 0.05
        np.testing.assert_allclose(std, np.log(2.0) * noise_scale, rtol=0.05)


def test_pooled_normalizer_by_hand():
    _, obs_size = _networks(2)
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    mean = jnp.concatenate([jnp.full(9, 1.0), jnp.full(9, 3.0)])
    std = jnp.concatenate([jnp.full(9, 1.0), jnp.full(9, 2.0)])
    stats = stats.replace(mean=dict(stats.mean, state=mean), std=dict(stats.std, state=std))
    pooled = pooled_normalizer(stats, 2)
    np.testing.assert_allclose(pooled.mean, 2.0)  # (1 + 3) / 2
    np.testing.assert_allclose(pooled.std, np.sqrt((1 + 4) / 2 + 1.0), rtol=1e-6)  # + spread of the means


def test_mirror_signs_by_hand():
    np.testing.assert_array_equal(mirror_signs(""), [[1, 1, 1]])
    np.testing.assert_array_equal(mirror_signs("x"), [[1, 1, 1], [-1, 1, 1]])
    np.testing.assert_array_equal(mirror_signs("xy"), [[1, 1, 1], [-1, 1, 1], [1, -1, 1], [-1, -1, 1]])


def test_policy_branches_by_hand():
    a, w = policy_branches("x", anchor=True)
    assert a.shape == (4, 9, 9) and w.shape == (4, 6, 6)
    for m in (a, w):  # a mirror's maps are diagonal
        np.testing.assert_array_equal(m, np.stack([np.diag(np.diagonal(x)) for x in m]))
    np.testing.assert_array_equal(np.diagonal(a, axis1=1, axis2=2),
                                  [[1, 1, 1] * 3, [0, 0, 1] * 3, [-1, 1, 1] * 3, [0, 0, 1] * 3])
    np.testing.assert_array_equal(np.diagonal(w, axis1=1, axis2=2), [[0.5] * 6, [-0.5, -0.5, 0, 0, 0, 0],
                                                                     [-0.5, 0.5, 0.5, 0.5, 0.5, 0.5], [0.5, -0.5, 0, 0, 0, 0]])
    a, w = policy_branches()
    np.testing.assert_array_equal(a, [np.eye(9)])
    np.testing.assert_array_equal(w, [np.eye(6)])
    # a quarter turn: (x, y) -> (-y, x) on position, velocity and acceleration; the locations
    # turned back, (x, y) -> (y, -x), and the x and y scales swapped
    np.testing.assert_array_equal(turn_matrices(4)[1], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    a, w = policy_branches(turns=4)
    assert a.shape == (4, 9, 9)
    s = np.arange(1.0, 10.0)
    np.testing.assert_array_equal(a[1] @ s, [-2, 1, 3, -5, 4, 6, -8, 7, 9])
    np.testing.assert_array_equal(4 * w[1] @ np.array([1.0, 2, 3, 4, 5, 6]), [2, -1, 3, 5, 4, 6])
    np.testing.assert_array_equal(a[2] @ s, [-1, -2, 3, -4, -5, 6, -7, -8, 9])  # half a turn


def _exported_locations(params, stats, F, state, **branches):
    """The one wide MLP that export writes for these weights, normaliser and branches, and its
    locations [n, F * 3] through the numpy policy on obs 'state' [n, F * 9]."""
    from morpholander_jax.policy_numpy import NumpyPolicy
    pooled = pooled_normalizer(stats, F)
    m, sd = np.asarray(pooled.mean[:9], np.float64), np.asarray(pooled.std[:9], np.float64)
    names = sorted(params["params"], key=lambda k: int(k.rsplit("_", 1)[1]))
    mlp = [(np.asarray(params["params"][n]["kernel"]), np.asarray(params["params"][n]["bias"])) for n in names]
    wide = branches_as_one_mlp(mlp, m, sd, **branches)
    arrays = {"obs_mean": m, "obs_std": sd}
    for i, (w, b) in enumerate(wide):
        arrays[f"layer{i}_kernel"], arrays[f"layer{i}_bias"] = w, b
    header = {"format": "morpholander-policy", "version": 1, "activation": "swish", "n_layers": len(wide),
              "obs_layout": list("abcdefghi"), "action_layout": list("xyz"), "action_max": 1.0}
    state = np.asarray(state)
    return wide, NumpyPolicy(header, arrays).location(state.reshape(len(state), F, 9)).reshape(len(state), F * 3)


@pytest.mark.parametrize("mirror,anchor,turns", [("x", False, 1), ("xy", False, 1), ("", True, 1), ("x", True, 1),
                                                 ("", False, 4), ("", True, 2)])
def test_symmetric_policy_holds_its_symmetries_and_exports_as_one_mlp(mirror, anchor, turns):
    """Trained weights stand-in (random, output layer at brax's scale) and a normaliser whose mean
    is neither symmetric nor 0: the set-point of a mirrored or turned input is the mirrored or
    turned set-point, the std that of the axis it maps to; straight above the target (Delta s 0
    along the mirrored axes, or horizontally 0 when turned) the push along them is 0; anchored, an
    input with no horizontal parts gets no horizontal push (any height, vertical speed, std); and
    the one wide MLP that export writes gives the same outputs through the numpy policy."""
    F = 2
    obs_size = {"state": (F * 9,), "privileged_state": (F * 15 + 6,)}
    net = make_team_networks(F, (16, 8), (16,), mirror=mirror, anchor=anchor, turns=turns)(
        obs_size, F * 3, running_statistics.normalize)
    params = net.policy_network.init(jax.random.PRNGKey(0))
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    mean = jax.random.normal(jax.random.PRNGKey(2), (F * 9,))
    std = 0.5 + jax.random.uniform(jax.random.PRNGKey(3), (F * 9,))
    stats = stats.replace(mean=dict(stats.mean, state=mean), std=dict(stats.std, state=std))
    s = jax.random.normal(jax.random.PRNGKey(1), (64, F * 9))
    apply = lambda x: net.policy_network.apply(stats, params, {"state": x, "privileged_state": jnp.zeros((64, 36))})  # noqa: E731
    out = apply(s)

    def per_follower(x, g):  # g [3, 3] applied to each follower's 3-vectors of x [64, F * k * 3]
        return np.einsum("ij,nkj->nki", g, np.asarray(x).reshape(64, -1, 3)).reshape(64, -1)

    for g in symmetry_group(mirror, turns)[1:]:
        mapped = apply(jnp.asarray(per_follower(s, g), jnp.float32))
        np.testing.assert_allclose(mapped[:, :F * 3], per_follower(out[:, :F * 3], g), atol=1e-5)
        np.testing.assert_allclose(mapped[:, F * 3:], per_follower(out[:, F * 3:], np.abs(g)), atol=1e-5)
    assert np.abs(out[:, :F * 3]).mean() > 1e-3  # not trivially zero
    on_axis = s * jnp.tile(jnp.asarray([0.0 if a in mirror else 1.0 for a in "xyz"]), 3 * F)
    for i, axis in enumerate("xy"):
        if axis in mirror:
            np.testing.assert_allclose(apply(on_axis)[:, i:F * 3:3], 0.0, atol=1e-6)
    vertical = apply(s * jnp.tile(jnp.asarray([0.0, 0.0, 1.0]), 3 * F))
    if anchor or turns > 1:
        np.testing.assert_allclose(vertical[:, 0:F * 3:3], 0.0, atol=1e-6)
        np.testing.assert_allclose(vertical[:, 1:F * 3:3], 0.0, atol=1e-6)
        assert np.abs(vertical[:, 2:F * 3:3]).mean() > 1e-3  # the vertical set-point is free

    wide, loc = _exported_locations(params, stats, F, s, mirror=mirror, anchor=anchor, turns=turns)
    n_b = 2 ** len(mirror) * turns * (2 if anchor else 1)
    assert [w.shape for w, _ in wide] == [(9, 16 * n_b), (16 * n_b, 8 * n_b), (8 * n_b, 6)]
    np.testing.assert_allclose(loc, out[:, :F * 3], atol=1e-5)


def test_zoom_branches_by_hand():
    a, w = policy_branches(anchor=True, zoom=4.0)
    assert a.shape == (3, 9, 9) and w.shape == (3, 6, 6)
    np.testing.assert_array_equal(np.diagonal(a, axis1=1, axis2=2),
                                  [[1] * 9, [4, 4] + [1] * 7, [0, 0, 1] * 3])
    np.testing.assert_array_equal(np.diagonal(w, axis1=1, axis2=2),
                                  [[0.5] * 6, [0.5] * 6, [-1, -1, 0, 0, 0, 0]])
    a1, w1 = policy_branches(turns=2, anchor=True)
    a, w = policy_branches(turns=2, anchor=True, zoom=3.0)
    assert a.shape == (6, 9, 9)
    zoom = np.diag([3.0, 3.0] + [1.0] * 7)
    for k in range(2):  # each turn: itself and zoomed at half weight, its anchor whole
        np.testing.assert_array_equal(a[3 * k:3 * k + 3], [a1[2 * k], a1[2 * k] @ zoom, a1[2 * k + 1]])
        np.testing.assert_array_equal(w[3 * k:3 * k + 3], [w1[2 * k] / 2, w1[2 * k] / 2, w1[2 * k + 1]])


@pytest.mark.parametrize("turns", [1, 2])
def test_zoomed_policy_is_the_mean_at_two_scales_and_exports_as_one_mlp(turns):
    """zoom 4, anchored, on the same weights and a non-symmetric normaliser: the outputs (locations
    and scales) are the mean of the unzoomed policy's at Delta s and at Delta s with its horizontal
    position x 4 (the anchor's input has no horizontal part for the zoom to scale); its export is
    one wide MLP with the same locations."""
    F = 2
    obs_size = {"state": (F * 9,), "privileged_state": (F * 15 + 6,)}
    nets = {z: make_team_networks(F, (16, 8), (16,), anchor=True, turns=turns, zoom=z)(
        obs_size, F * 3, running_statistics.normalize) for z in (1.0, 4.0)}
    params = nets[4.0].policy_network.init(jax.random.PRNGKey(0))
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    stats = stats.replace(mean=dict(stats.mean, state=jax.random.normal(jax.random.PRNGKey(2), (F * 9,))),
                          std=dict(stats.std, state=0.5 + jax.random.uniform(jax.random.PRNGKey(3), (F * 9,))))
    s = jax.random.normal(jax.random.PRNGKey(1), (64, F * 9))
    zoomed = s * jnp.tile(jnp.asarray([4.0, 4.0] + [1.0] * 7), F)

    def out(z, x):
        return np.asarray(nets[z].policy_network.apply(stats, params, {"state": x, "privileged_state": jnp.zeros((64, 36))}))

    np.testing.assert_allclose(out(4.0, s), (out(1.0, s) + out(1.0, zoomed)) / 2, atol=1e-5)
    assert np.abs(out(1.0, zoomed) - out(1.0, s)).mean() > 1e-3  # the zoom changes the input
    wide, loc = _exported_locations(params, stats, F, s, anchor=True, turns=turns, zoom=4.0)
    assert wide[0][0].shape == (9, 16 * 3 * turns)
    np.testing.assert_allclose(loc, out(4.0, s)[:, :F * 3], atol=1e-5)


def test_partly_symmetric_policy_is_the_plain_and_the_symmetric_mixed():
    """symmetry_weight 0.3 with quarter turns and the anchor, on the same weights and normaliser:
    0.7 of the anchored plain MLP plus 0.3 of the anchored turned average, locations and scales;
    its export is the same one wide MLP."""
    F = 2
    obs_size = {"state": (F * 9,), "privileged_state": (F * 15 + 6,)}
    nets = {w: make_team_networks(F, (16, 8), (16,), anchor=True, turns=t, symmetry_weight=w)(
        obs_size, F * 3, running_statistics.normalize) for t, w in ((1, 0.0), (4, 1.0), (4, 0.3))}
    params = nets[0.3].policy_network.init(jax.random.PRNGKey(0))
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    stats = stats.replace(mean=dict(stats.mean, state=jax.random.normal(jax.random.PRNGKey(2), (F * 9,))),
                          std=dict(stats.std, state=0.5 + jax.random.uniform(jax.random.PRNGKey(3), (F * 9,))))
    obs = {"state": jax.random.normal(jax.random.PRNGKey(1), (64, F * 9)), "privileged_state": jnp.zeros((64, 36))}
    out = {w: np.asarray(n.policy_network.apply(stats, params, obs)) for w, n in nets.items()}
    np.testing.assert_allclose(out[0.3], 0.7 * out[0.0] + 0.3 * out[1.0], atol=1e-5)
    assert np.abs(out[1.0] - out[0.0]).mean() > 1e-3  # the two parts differ
    _, loc = _exported_locations(params, stats, F, obs["state"], anchor=True, turns=4, symmetry_weight=0.3)
    np.testing.assert_allclose(loc, out[0.3][:, :F * 3], atol=1e-5)


def test_plan_splits_intervals_epochs_and_steps():
    cfg = override(TrainConfig(), ["ppo.num_timesteps=100000", "ppo.num_evals=6", "curriculum.hold_fraction=0.2",
                                   "ppo.batch_size=64", "ppo.num_minibatches=4", "ppo.unroll_length=20",
                                   "ppo.num_envs=64"])
    stages = plan(cfg)
    per = 64 * 4 * 20
    # one segment for every curriculum stage: 5 intervals of ceil(100000 / (5 * 5120)) = 4 training steps
    assert [s.name for s in stages] == ["train"] and stages[0].evals == 5 and stages[0].steps_per_eval == 4
    # an epoch is one training step (a stop request takes effect between two)
    assert (stages[0].epochs_per_eval, stages[0].steps_per_epoch) == (4, 1)
    assert total_env_steps(cfg, stages) == 20 * per >= 100000
    assert eval_steps(cfg, stages) == [(0, 4 * per), (0, 8 * per), (0, 12 * per), (0, 16 * per), (0, 20 * per)]
    assert plan(override(cfg, ["curriculum.hold_fraction=0.7"])) == stages  # the curriculum is not in the plan
    cpu = plan(override(TrainConfig(), ["ppo.num_timesteps=256000", "ppo.num_evals=5", "ppo.num_envs=32",
                                        "ppo.batch_size=32", "ppo.unroll_length=10", "curriculum.hold_fraction=0"]))
    assert [(s.evals, s.epochs_per_eval, s.steps_per_epoch) for s in cpu] == [(4, 50, 1)]


def test_curriculum_stage_and_growth_by_env_step():
    """Hand values: 20 training steps of 5120 env steps (102400), hold_fraction 0.25 -> hold for
    the first 5 steps (25600 env steps); over the land stage (76800 env steps) air starts fall
    from 0.5 by 0.4 and the start distance grows from 1.0 by 0.5; the layout turns within 1.5 rad
    in training and not in an evaluation."""
    cfg = override(TrainConfig(), ["ppo.num_timesteps=100000", "ppo.num_evals=6", "curriculum.hold_fraction=0.25",
                                   "ppo.batch_size=64", "ppo.num_minibatches=4", "ppo.unroll_length=20",
                                   "ppo.num_envs=64", "env.task.air_start_fraction=0.5",
                                   "curriculum.air_start_fraction_change=-0.4", "env.task.start_distance=1.0",
                                   "curriculum.start_distance_change=0.5", "env.task.hold_radius=0.2",
                                   "env.task.layout_yaw_range=1.5"])
    assert curriculum.hold_steps(cfg) == 25600
    v = curriculum.values(cfg)

    def at(step, fn=curriculum.now, *args):
        return {k: float(x) for k, x in fn(v, step, *args).items()}

    assert at(0) == pytest.approx({"hold": 1.0, "air_start_fraction": 0.5, "start_distance": 1.0, "hold_radius": 0.2,
                                   "layout_yaw_range": 1.5})
    assert at(4 * 5120)["hold"] == 1.0 and at(5 * 5120)["hold"] == 0.0  # the 6th step is the first to land
    assert at(25600 + 38400) == pytest.approx({"hold": 0.0, "air_start_fraction": 0.3, "start_distance": 1.25,
                                               "hold_radius": 0.2, "layout_yaw_range": 1.5})  # half way
    assert at(102400) == pytest.approx({"hold": 0.0, "air_start_fraction": 0.1, "start_distance": 1.5,
                                        "hold_radius": 0.2, "layout_yaw_range": 1.5})
    # an evaluation: the last training step's stage and geometry, no air starts, the paper's layout
    assert at(5 * 5120, curriculum.evaluated, 5120) == pytest.approx(
        {"hold": 1.0, "air_start_fraction": 0.0, "start_distance": 1.0, "hold_radius": 0.2, "layout_yaw_range": 0.0})
    assert at(0, curriculum.evaluated, 5120)["hold"] == 1.0 and at(6 * 5120, curriculum.evaluated, 5120)["hold"] == 0.0
    assert [curriculum.stage_at(cfg, s) for s in (0, 5 * 5120, 6 * 5120)] == [0, 0, 1]  # envs.STAGES: hold, land
    none = override(cfg, ["curriculum.hold_fraction=0"])
    assert curriculum.stage_at(none, 0) == 1 and float(curriculum.now(curriculum.values(none), 0)["hold"]) == 0.0


@pytest.mark.parametrize("sets, message", [
    (["curriculum.air_start_fraction_change=0.8"], "air_start_fraction_change: takes env.task.air_start_fraction to 1.1"),
    (["curriculum.start_distance_change=2"], "curriculum.start_distance_change: takes env.task.start_distance to 3.5"),
    (["curriculum.start_distance_change=-2"], "curriculum.start_distance_change: takes env.task.start_distance to -0.5"),
    (["curriculum.hold_fraction=1.5"], "curriculum.hold_fraction: must be in"),
])
def test_bad_curriculum_names_the_key(sets, message):
    with pytest.raises(ConfigError, match=message):
        validate(override(TrainConfig(), sets))


def _save(ck, step, stage, landed, score):
    state = {"params": {"w": np.full(2, step, np.float32)}}
    ck.save(step, state, {"stage": stage, "evals_done": 0, "eval": None if landed is None else
                          {"landed_fraction": landed, "landing_score_cm": score}})


def test_learning_rate_schedules_by_hand():
    # adaptive KL (desired 0.01): KL 0.03 > 0.02 divides by 1.5, 0.004 < 0.005 multiplies, 0.01 keeps,
    # KL 0 (no update yet) keeps; the bounds [1e-5, 1e-2] hold
    lr = jnp.float32(1e-3)
    got = [float(adaptive_kl(lr, jnp.float32(kl), jnp.float32(0.01))) for kl in (0.03, 0.004, 0.01, 0.0)]
    np.testing.assert_allclose(got, [1e-3 / 1.5, 1.5e-3, 1e-3, 1e-3], rtol=1e-6)
    assert float(adaptive_kl(jnp.float32(9e-3), jnp.float32(1e-4), jnp.float32(0.01))) == pytest.approx(1e-2)
    assert float(adaptive_kl(jnp.float32(1.2e-5), jnp.float32(1.0), jnp.float32(0.01))) == pytest.approx(1e-5)
    # linear: 3/4 of the run done leaves a quarter; past the end, 0; beyond 2^32 env steps as well
    steps = lambda n: types.UInt64(hi=jnp.uint32(n >> 32), lo=jnp.uint32(n & 0xFFFFFFFF))  # noqa: E731
    assert float(linear_decay(jnp.float32(1e-3), steps(750), 1000)) == pytest.approx(2.5e-4)
    assert float(linear_decay(jnp.float32(1e-3), steps(2000), 1000)) == 0.0
    assert float(linear_decay(jnp.float32(1e-3), steps(3 << 31), 1 << 33)) == pytest.approx(2.5e-4)


def test_policy_moving_average_by_hand():
    """Decay 0 is the trained weights; with 0.5, update 0 drops the initial weights, update 1
    averages the first two alike, then each new one weighs 1/2; the average is leaf by leaf."""
    tree = lambda a, b: {"w": jnp.float32(a), "b": {"x": jnp.float32(b)}}  # noqa: E731
    init, p0, p1, p2 = tree(100.0, -100.0), tree(1.0, 2.0), tree(3.0, 6.0), tree(5.0, 10.0)
    assert moving_average(init, p2, jnp.float32(0.0), jnp.float32(7.0)) == p2
    avg = init
    for n, p in enumerate((p0, p1, p2)):
        avg = moving_average(avg, p, jnp.float32(0.5), jnp.float32(n))
        if n == 0:
            assert avg == p0
    # (1 + 3) / 2 = 2, then 0.5 * 2 + 0.5 * 5 = 3.5; (2 + 6) / 2 = 4, then 7
    assert float(avg["w"]) == pytest.approx(3.5) and float(avg["b"]["x"]) == pytest.approx(7.0)
    # decay 0.9 after 3 updates: d = min(0.9, 3/4) = 0.75
    assert float(moving_average(tree(4.0, 0.0), tree(8.0, 0.0), jnp.float32(0.9), jnp.float32(3.0))["w"]) == 5.0
    assert float(moving_average(tree(4.0, 0.0), tree(8.0, 0.0), jnp.float32(0.9), jnp.float32(99.0))["w"]) \
        == pytest.approx(4.4)


def test_checkpoints_keep_the_latest_and_the_best(tmp_path):
    """The best is kept past `keep`; it ranks by stage, then landed, then the landing score."""
    ck = Checkpoints(tmp_path / "c", keep=2)
    _save(ck, 0, 0, 0.0, 150.0)
    _save(ck, 10, 0, 0.0, 40.0)  # the best while in stage 0
    _save(ck, 20, 1, 0.0, 90.0)  # a later stage outranks it
    _save(ck, 30, 1, 0.0, 60.0)
    _save(ck, 40, 1, 0.5, 80.0)  # more landed outranks a lower score
    _save(ck, 50, 1, 0.5, 85.0)
    _save(ck, 60, 1, 0.25, float("nan"))
    assert ck.steps() == [40, 50, 60] and ck.best_step() == 40
    assert ck.select("best")[0] == 40 and "best of 3" in ck.select("best")[1] and "0.50 landed" in ck.select("best")[1]
    assert ck.select("latest") == (60, "latest") and ck.select(50) == (50, "step 50")
    with pytest.raises(ValueError, match="no checkpoint at step 7"):
        ck.select(7)
    np.testing.assert_array_equal(ck.restore(40)["params"]["w"], [40, 40])
    ck.close()
    unevaluated = Checkpoints(tmp_path / "u")
    _save(unevaluated, 5, 0, None, None)
    assert unevaluated.select("best") == (5, "latest (no checkpoint has an evaluation)")
    unevaluated.close()


def test_rank_and_selection_parsing():
    assert rank({"stage": 0}) is None
    assert rank({"stage": 1, "eval": {"landed_fraction": 0.0, "landing_score_cm": 10.0}}) > \
        rank({"stage": 0, "eval": {"landed_fraction": 1.0, "landing_score_cm": 1.0}})
    assert parse_selection("best") == "best" and parse_selection("latest") == "latest" and parse_selection("640") == 640
    for bad in ("worst", "-1", "1.5"):
        with pytest.raises(ValueError, match="--checkpoint must be best, latest or an env step"):
            parse_selection(bad)


def test_landing_score_counts_a_crash_at_the_edge():
    env = EnvConfig()
    per_world = {"crash": np.array([0.0, 1.0, 0.0]), "blowup": np.array([0.0, 0.0, 1.0]),
                 "landing_error_cm": np.array([12.0, 3.0, 4.0]), "landed_fraction": np.array([0.5, 0.0, 0.0]),
                 "reward": np.array([1.0, 2.0, 3.0]), "episode_steps": np.array([400.0, 100.0, 50.0]),
                 "landed_count": np.array([1.0, 0.0, 2.0]), "landed_shift_cm_total": np.array([3.0, 0.0, 1.5])}
    np.testing.assert_allclose(landing_score_cm(per_world, env), [12.0, 158.0, 158.0])
    m = summarize(per_world, 2.0, env)
    assert m["eval/episode_reward"] == 2.0 and m["eval/episode_reward_std"] == pytest.approx(np.std([1, 2, 3]))
    assert m["eval/episode_landing_error_cm"] == pytest.approx(19 / 3) and m["eval/avg_episode_length"] == 550 / 3
    assert m["eval/landing_score_cm"] == pytest.approx(328 / 3) and m["eval/sps"] == 3 * env.episode_steps / 2.0
    assert m["eval/landed_shift_cm"] == pytest.approx(4.5 / 3)  # over the 3 followers landed, not the worlds
    none = summarize({**per_world, "landed_count": np.zeros(3), "landed_shift_cm_total": np.zeros(3)}, 2.0, env)
    assert np.isnan(none["eval/landed_shift_cm"])


def test_config_json_round_trip():
    cfg = override(TrainConfig(), ["env.task.scenario=uneven", "ppo.policy_hidden=(32, 32, 32)", "seed=7"])
    back = from_dict(TrainConfig, json.loads(json.dumps(to_dict(cfg))))
    assert back == cfg
    with pytest.raises(ConfigError, match="unknown config keys"):
        from_dict(TrainConfig, {"nope": 1})


@pytest.mark.parametrize("item, message", [
    ("ppo.nope=1", "unknown config key 'ppo.nope'"),
    ("ppo.num_envs=-4", "ppo.num_envs: must be > 0"),
    ("ppo.num_envs=48", "ppo.batch_size: batch_size \\* num_minibatches = 256 must be a multiple of num_envs = 48"),
    ("env.task.scenario=moon", "env.task.scenario: must be one of"),
    ("env.task.policy_hz=7", "env.task.policy_hz: must divide"),
    ("ppo.learning_rate_schedule=cosine", "ppo.learning_rate_schedule: must be one of constant, linear, adaptive_kl"),
    ("ppo.policy_mirror=z", "ppo.policy_mirror: must be distinct letters of 'xy'"),
    ("ppo.policy_mirror=xx", "ppo.policy_mirror: must be distinct letters of 'xy'"),
    ("ppo.policy_anchor=2", "ppo.policy_anchor"),
    ("ppo.policy_turns=3", "ppo.policy_turns: must be one of 1, 2, 4"),
    ("ppo.policy_symmetry_weight=1.5", "ppo.policy_symmetry_weight: must be in"),
    ("ppo.policy_zoom=0.5", "ppo.policy_zoom: must be >= 1"),
    ("ppo.policy_ema=1", "ppo.policy_ema: must be in"),
    ("env.task.relocated_share=-0.1", "env.task.relocated_share: must be in"),
    ("ppo.policy_turns=4 ppo.policy_mirror=x", "ppo.policy_turns: a turn by 180 degrees after a mirror is the mirror of y"),
])
def test_bad_config_is_rejected(item, message):
    with pytest.raises(ConfigError, match=message):
        validate(override(TrainConfig(), item.split()))


@pytest.mark.parametrize("args, message", [
    (["--set", "ppo.num_envs=48"], "must be a multiple of num_envs"),
    (["--set", "env.task.scenario=moon"], "env.task.scenario"),
    (["--config", "experiments/none.py"], "no such file"),
    (["--resume", "runs/does-not-exist"], "no config.json"),
])
def test_cli_train_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "run"
    extra = [] if "--resume" in args else ["--out", str(out)]
    proc = subprocess.run([sys.executable, "-m", "morpholander_jax", "train", *args, *extra],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("morpholander_jax train: error:") and message in last
    assert not out.exists()


@pytest.mark.parametrize("command", ["export", "eval"])
def test_cli_bad_checkpoint_exits_2_and_writes_nothing(tmp_path, capsys, command):
    from policy_fixtures import fake_run

    from morpholander_jax.cli import main

    def exits_2(args, message):
        try:
            status = main(args)
        except SystemExit as exc:  # argparse
            status = exc.code
        err = capsys.readouterr().err
        assert status == 2 and err.count("\n") == 1, err
        assert err.startswith(f"morpholander_jax {command}: error:") and message in err, err

    run = tmp_path / "run"
    fake_run(run)
    before = sorted(p.name for p in run.iterdir())
    target = ["--run", str(run)] if command == "export" else ["--policy", str(run), "--out", str(tmp_path / "e")]
    exits_2([command, *target, "--checkpoint", "worst"], "must be best, latest or an env step")
    exits_2([command, *target, "--checkpoint", "7"], "no checkpoint at step 7 (have [12345])")
    exits_2([command, "--run" if command == "export" else "--policy", str(tmp_path / "none")], "none")
    assert sorted(p.name for p in run.iterdir()) == before and not (tmp_path / "e").exists()
