"""The crash tests by hand: two followers' hulls, a follower at the leader's base (the scenario
mix steps in test_env.py)."""
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from morpholander_jax.envs import EnvConfig, TaskConfig
from morpholander_jax.envs.episode_end import collided, touching_leader, under_leader
from morpholander_jax.envs.scenarios import EVEN, RELOCATED, UNEVEN, draw_scenario, pads_at, sample_start
from morpholander_jax.system import Team


def test_followers_collide_when_hulls_overlap():
    team = Team()
    r, h = team.hull_radius, team.hull_half_height
    assert 0.06 < r < 0.08 and h == 0.012  # the rotor tips: 46 mm arm + 23 mm rotor disc
    apart = jnp.array([[0.0, 0.0, 0.5], [2 * r + 0.001, 0.0, 0.5]])
    close = jnp.array([[0.0, 0.0, 0.5], [2 * r - 0.001, 0.0, 0.5 + 2 * h - 0.001]])
    above = jnp.array([[0.0, 0.0, 0.5], [0.01, 0.0, 0.5 + 2 * h + 0.001]])
    assert not bool(collided(team, apart))
    assert bool(collided(team, close))
    assert not bool(collided(team, above))
    assert not bool(collided(team, jnp.zeros((1, 3))))  # one follower: nothing to hit


def _turned_base(team, centre):
    """Data-like geom poses: every geom at `centre`, turned 90 deg about z (local x is world y)."""
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    n = team.mj_model.ngeom
    data = SimpleNamespace(geom_xpos=np.tile(centre, (n, 1)), geom_xmat=np.tile(turn, (n, 1, 1)))
    return data, turn


def test_under_the_leader_base_is_where_the_legs_are():
    """By hand, in the base box's frame (turned and lifted): within the footprint grown by the
    hull radius and below the box's bottom."""
    team = Team()
    (sx, sy, sz), r = team.base_half_size, team.hull_radius
    centre = np.array([0.3, -0.2, 0.25])
    data, turn = _turned_base(team, centre)
    local = np.array([[0.0, 0.0, -sz - 0.01],  # under the base
                      [sx + r - 0.002, 0.0, -sz - 0.05],  # under its edge: rotor tips over the footprint
                      [sx + r + 0.002, 0.0, -sz - 0.05],  # just clear of it
                      [0.0, sy + r - 0.002, -0.1],  # along local y
                      [0.0, 0.0, 0.0]])  # inside the box itself: touching, not under (below)
    pos = centre + local @ turn.T
    np.testing.assert_array_equal(np.asarray(under_leader(team, data, jnp.asarray(pos))),
                                  [True, True, False, True, False])


def test_touching_the_leader_by_hand():
    """The hull (radius r, half height h) within 5 mm of the base box or a pad box; here every
    box is centred at `centre`, so the largest (the base) decides."""
    team = Team()
    (sx, _, sz), r, h = team.base_half_size, team.hull_radius, team.hull_half_height
    centre = np.array([0.0, 0.0, 0.2])
    data, turn = _turned_base(team, centre)
    local = np.array([[0.0, 0.0, sz + h + 0.004],  # resting on top (4 mm clearance)
                      [0.0, 0.0, sz + h + 0.006],  # 6 mm above
                      [sx + r - 0.001, 0.0, 0.0],  # at its side
                      [sx + r + 0.001, 0.0, 0.0]])  # clear of its side
    pos = centre + local @ turn.T
    np.testing.assert_array_equal(np.asarray(touching_leader(team, data, jnp.asarray(pos))),
                                  [True, False, True, False])


def test_air_starts_hover_near_the_pads_and_never_in_relocated():
    """task.air_start_fraction: that share of even / uneven episodes starts hovering within
    hold_radius of the hover point above the pad (as in stage 1); relocated always starts on the
    pads. Drawn per episode."""
    cfg = EnvConfig(task=TaskConfig(scenario="even", air_start_fraction=0.5))
    team = Team(cfg.system)
    pads = np.array([1, 0])
    heights = jnp.zeros(team.hfield_shape)

    def draw(key, scenario):
        s = sample_start(cfg, team, pads, key, heights, scenario)
        landing = pads_at(team, s.leader_pose)[pads] + jnp.array([0.0, 0.0, team.hull_half_height])
        return s.hover, jnp.linalg.norm(s.follower_pos - landing - jnp.array([0.0, 0.0, cfg.task.hover_height]), axis=-1)

    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    hover, dist = (np.asarray(x) for x in jax.jit(jax.vmap(draw, in_axes=(0, None)))(keys, EVEN))
    assert 16 < hover.sum() < 48  # about half
    assert np.all(dist[hover] < cfg.task.hold_radius + 1e-6) and np.all(dist[~hover] > 1.0)  # else on the ground
    hover, _ = jax.jit(jax.vmap(draw, in_axes=(0, None)))(keys, RELOCATED)
    assert not np.any(np.asarray(hover))


def test_layout_yaw_range_turns_the_whole_start_layout():
    """task.layout_yaw_range: the leader, its pads and the followers' start line turn together
    about the terrain centre (the geometry between them is unchanged: each follower keeps its
    distance to its pad and to the leader, within the start jitters); 0 is the paper's layout."""
    base = EnvConfig(task=TaskConfig(scenario="even", air_start_fraction=0.0))
    turned = EnvConfig(task=TaskConfig(scenario="even", air_start_fraction=0.0, layout_yaw_range=np.pi))
    team = Team(base.system)
    pads = np.array([1, 0])
    heights = jnp.zeros(team.hfield_shape)

    def draw(cfg):
        def one(key):
            s = sample_start(cfg, team, pads, key, heights, EVEN)
            landing = pads_at(team, s.leader_pose)[pads]
            return (s.follower_pos, s.leader_xy, s.leader_yaw,
                    jnp.linalg.norm((s.follower_pos - landing)[:, :2], axis=-1))
        return [np.asarray(x) for x in jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(3), 256))]

    pos0, leader0, yaw0, to_pad0 = draw(base)
    pos1, leader1, yaw1, to_pad1 = draw(turned)
    assert np.all(leader0[:, 0] < -0.6) and np.all(pos0[..., 0] > 0.6)  # the paper's: leader at -x, followers at +x
    # by hand: leader 0.75 m on one side of the centre, the start line 0.75 m on the other, jitters 0.1 m each
    np.testing.assert_allclose(np.linalg.norm(leader1, axis=-1), 0.75, atol=0.1 + 1e-6)
    np.testing.assert_allclose(np.linalg.norm(pos1[..., :2] - leader1[:, None], axis=-1),
                               np.linalg.norm(pos0[..., :2] - leader0[:, None], axis=-1), atol=0.4)
    assert abs(np.mean(to_pad1) - np.mean(to_pad0)) < 0.02  # the same approach lengths on average
    direction = np.arctan2(leader1[:, 1], leader1[:, 0])  # the leader's side of the centre, all around
    assert np.histogram(direction, bins=4, range=(-np.pi, np.pi))[0].min() > 40
    # the leader's yaw turns with its side of the centre, so its pads still face the start line
    offset = np.angle(np.exp(1j * (yaw1 - (direction - np.pi))))
    assert np.all(np.abs(offset) <= base.task.leader_yaw_range + 0.2)


def test_touchdown_radius_narrows_the_landing_rule():
    """task.touchdown_radius: resting counts (motors off, landed) only that near the pad's centre;
    0 or more than the pad's half width is the whole pad."""
    from morpholander_jax.envs import LandingEnv
    from morpholander_jax.envs.episode_end import resting
    whole = LandingEnv(EnvConfig())
    assert whole.touchdown_radius == whole.pad_half and 0.08 < whole.pad_half < 0.1
    assert LandingEnv(EnvConfig(task=TaskConfig(touchdown_radius=1.0))).touchdown_radius == whole.pad_half
    inner = LandingEnv(EnvConfig(task=TaskConfig(touchdown_radius=0.03)))
    horiz = np.array([0.02, 0.04, 0.085])
    rule = lambda env: resting(horiz, np.zeros(3), np.zeros(3), np.zeros(3), env.touchdown_radius,  # noqa: E731
                               env.cfg.task.land_height, env.cfg.task.land_speed)
    np.testing.assert_array_equal(rule(inner), [True, False, False])
    np.testing.assert_array_equal(rule(whole), [True, True, True])


def test_mix_draws_relocated_at_the_configured_odds():
    """A flat world's episode is `relocated` at the odds `relocated_share`, else `even`; a rough
    world's is always `uneven`."""
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    flat, rough = jnp.zeros((4, 4)), jnp.full((4, 4), 0.01)
    for share in (0.0, 0.25, 0.5, 1.0):
        cfg = EnvConfig(task=TaskConfig(scenario="mix", relocated_share=share))
        ids = np.asarray(jax.vmap(lambda k: draw_scenario(cfg, flat, k))(keys))  # noqa: B023
        assert set(np.unique(ids)) <= {EVEN, RELOCATED}
        assert abs(np.mean(ids == RELOCATED) - share) < 0.025
        assert np.all(np.asarray(jax.vmap(lambda k: draw_scenario(cfg, rough, k))(keys)) == UNEVEN)  # noqa: B023
