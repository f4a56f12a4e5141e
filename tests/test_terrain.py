"""Terrain generation: determinism, bounds, kinds, and the MuJoCo layout."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morpholander_jax.config import ConfigError, validate
from morpholander_jax.sim import terrain
from morpholander_jax.sim.terrain import TerrainConfig

SHAPE = (64, 64, 1.6, 1.6)


def _gen(key, cfg):
    return jax.jit(lambda k: terrain.generate(k, cfg, *SHAPE))(key)


def test_deterministic_per_key():
    cfg = TerrainConfig()
    a = _gen(jax.random.PRNGKey(3), cfg)
    b = _gen(jax.random.PRNGKey(3), cfg)
    c = _gen(jax.random.PRNGKey(4), cfg)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("kind", range(4))
def test_amplitude_bounds(kind):
    weights = tuple(float(i == kind) for i in range(4))
    cfg = TerrainConfig(weights=weights, difficulty=0.8)
    keys = jax.random.split(jax.random.PRNGKey(0), 16)
    h = jax.vmap(lambda k: terrain.generate(k, cfg, *SHAPE))(keys)
    assert float(h.min()) >= 0.0
    # Bumps and steps scale with difficulty; a slope's angle does, its plateau height does not.
    cap = [0.0, cfg.max_bump_height * cfg.difficulty, cfg.max_step_height * cfg.difficulty, cfg.max_step_height][kind]
    assert float(h.max()) <= cap + 1e-6
    if kind > 0:
        assert float(h.max()) > 0.5 * cap  # the kind really produces relief


def test_flat_difficulty_is_flat():
    cfg = TerrainConfig(difficulty=0.0)
    keys = jax.random.split(jax.random.PRNGKey(1), 8)
    h = jax.vmap(lambda k: terrain.generate(k, cfg, *SHAPE))(keys)
    assert float(jnp.abs(h).max()) == 0.0


def test_batch_is_varied():
    keys = jax.random.split(jax.random.PRNGKey(2), 8)
    h = np.asarray(jax.vmap(lambda k: terrain.generate(k, TerrainConfig(), *SHAPE))(keys))
    assert len({arr.tobytes() for arr in h}) == 8


def test_slope_angle_and_step_height():
    cfg = TerrainConfig(weights=(0, 0, 0, 1.0), difficulty=1.0, step_offset=0.0, max_step_height=1.0)
    h = np.asarray(_gen(jax.random.PRNGKey(5), cfg))
    grad = np.gradient(h, 3.2 / 63)
    slope = np.hypot(*grad)
    rising = slope[(h > 0.05) & (h < 0.5)]
    np.testing.assert_allclose(np.median(rising), np.tan(np.deg2rad(10.0)), rtol=0.02)
    step = TerrainConfig(weights=(0, 0, 1.0, 0), difficulty=0.5)
    hs = np.asarray(_gen(jax.random.PRNGKey(6), step))
    np.testing.assert_allclose(np.unique(hs), [0.0, 0.025], atol=1e-7)


def test_height_at_matches_grid_and_layout():
    x, y = terrain.grid(64, 64, 1.6, 1.6)
    h = 0.1 * (x + 1.6) + 0.01 * (y + 1.6)  # a plane: bilinear is exact
    pts = jnp.array([[0.3, -0.7], [-1.2, 1.1], [0.0, 0.0]])
    got = terrain.height_at(h, pts, 1.6, 1.6)
    want = 0.1 * (pts[:, 0] + 1.6) + 0.01 * (pts[:, 1] + 1.6)
    np.testing.assert_allclose(got, want, atol=1e-6)
    data = terrain.to_hfield_data(h, 0.15)
    # MuJoCo row-major: row i is y, column j is x.
    np.testing.assert_allclose(data[5 * 64 + 7] * 0.15, h[5, 7])
    assert float(x[0, 7]) > float(x[0, 6]) and float(y[5, 0]) > float(y[4, 0])


def test_config_validation_names_key():
    with pytest.raises(ConfigError, match="difficulty"):
        validate(TerrainConfig(difficulty=1.5))
    with pytest.raises(ConfigError, match="weights"):
        validate(TerrainConfig(weights=(0.0, 0.0, 0.0, 0.0)))
