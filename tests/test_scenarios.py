"""The follower collision test and the precision reward, by hand (the scenario mix steps in
test_env.py)."""
import dataclasses

import jax.numpy as jnp
import numpy as np

from morpholander_jax.envs import RewardConfig
from morpholander_jax.envs.rewards import RewardInputs, reward_terms
from morpholander_jax.envs.scenarios import collided
from morpholander_jax.system import Team

W = 12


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


def test_precision_term_by_hand():
    cfg = RewardConfig(distance=1.0, velocity=0.0, acceleration=0.0, effort=0.0, proximity=2.0, proximity_radius=0.05,
                       precision=3.0, precision_radius=0.01, landed=10.0, crashed=50.0)
    delta = jnp.zeros((2, 9)).at[0, 0].set(0.004).at[1, 1].set(0.03)  # 4 mm and 3 cm off
    action = jnp.zeros((2, 3))
    args = (jnp.zeros(2), jnp.array(0.0), jnp.array(0.0), jnp.array(7.0))
    terms = reward_terms(cfg, RewardInputs(delta, action, *args))
    np.testing.assert_allclose(terms["precision"], 3.0 * (np.exp(-0.4) + np.exp(-3.0)), rtol=1e-6)
    # finishing at rest: the 7 steps left pay proximity, precision and the distance cost where each landed
    at_rest = dataclasses.replace(cfg, finish_at_rest=True)
    done = reward_terms(at_rest, RewardInputs(delta, action, jnp.array([1.0, 0.0]), jnp.array(0.0), jnp.array(1.0), jnp.array(7.0)))
    per_step = 2 * 2.0 + 3.0 * (np.exp(-0.4) + np.exp(-3.0)) - (0.004 + 0.03)
    np.testing.assert_allclose(done["landed"], 10.0 + 7 * per_step, rtol=1e-6)
