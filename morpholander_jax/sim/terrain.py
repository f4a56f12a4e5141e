"""Pure-JAX heightfield terrains, one per world, from a PRNG key and a difficulty in [0, 1].

Kinds: flat, bumps (Gaussian mounds), steps (a raised plateau whose edge passes near the
leader), slope (a ramp of angle `difficulty * max_slope_deg` capped at the step height).
Heights are metres >= 0 on a [nrow, ncol] grid covering [-sx, sx] x [-sy, sy]; row i is
y = -sy + 2 sy i / (nrow - 1), column j is x likewise (MuJoCo's hfield layout). MuJoCo scales
`hfield_data` by the elevation size, so `to_hfield_data` divides by it.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from morpholander_jax.config import require

KINDS = ("flat", "bumps", "steps", "slope")


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """Terrain distribution. `weights` are the probabilities of KINDS, in that order."""

    difficulty: float = 1.0
    weights: tuple[float, float, float, float] = (0.0, 0.4, 0.3, 0.3)
    max_bump_height: float = 0.05  # m, at difficulty 1
    n_bumps: int = 12
    bump_width: tuple[float, float] = (0.08, 0.3)  # m, Gaussian sigma range
    max_step_height: float = 0.05  # m
    step_offset: float = 0.15  # m, how far from the leader the step edge may pass
    max_slope_deg: float = 10.0
    clear_radius: float = 0.0  # m, flatten a disk around each follower start (0: off)

    def validate(self):
        require(0.0 <= self.difficulty <= 1.0, "difficulty", f"must be in [0, 1], got {self.difficulty}")
        require(all(w >= 0 for w in self.weights) and sum(self.weights) > 0, "weights",
                f"must be >= 0 with a positive sum, got {self.weights}")
        require(self.n_bumps >= 1, "n_bumps", f"must be >= 1, got {self.n_bumps}")
        require(0 < self.bump_width[0] <= self.bump_width[1], "bump_width", f"needs 0 < min <= max, got {self.bump_width}")
        for name in ("max_bump_height", "max_step_height", "max_slope_deg", "step_offset"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")


def grid(nrow: int, ncol: int, sx: float, sy: float) -> tuple[jax.Array, jax.Array]:
    """World x, y of every sample: two [nrow, ncol] arrays."""
    xs = jnp.linspace(-sx, sx, ncol)
    ys = jnp.linspace(-sy, sy, nrow)
    return jnp.meshgrid(xs, ys, indexing="xy")


def flat(x: jax.Array) -> jax.Array:
    return jnp.zeros_like(x)


def bumps(key, x, y, height, n: int, width: tuple[float, float]) -> jax.Array:
    """Sum of `n` Gaussian mounds with random centres, widths and heights, clipped to `height`."""
    kc, kw, kh = jax.random.split(key, 3)
    sx, sy = jnp.max(x), jnp.max(y)
    centres = jax.random.uniform(kc, (n, 2), minval=-1.0, maxval=1.0) * jnp.array([sx, sy])
    sigma = jax.random.uniform(kw, (n,), minval=width[0], maxval=width[1])
    amp = jax.random.uniform(kh, (n,), minval=0.3, maxval=1.0) * height
    d2 = (x[None] - centres[:, 0, None, None]) ** 2 + (y[None] - centres[:, 1, None, None]) ** 2
    field = jnp.sum(amp[:, None, None] * jnp.exp(-0.5 * d2 / sigma[:, None, None] ** 2), axis=0)
    return jnp.clip(field, 0.0, height)


def _edge(key, x, y, offset):
    """Signed distance to a random line passing within `offset` of the origin."""
    ka, ko = jax.random.split(key)
    angle = jax.random.uniform(ka, (), minval=-jnp.pi, maxval=jnp.pi)
    shift = jax.random.uniform(ko, (), minval=-offset, maxval=offset)
    return x * jnp.cos(angle) + y * jnp.sin(angle) - shift


def steps(key, x, y, height, offset) -> jax.Array:
    """A plateau of `height` on one side of a random edge near the leader."""
    return jnp.where(_edge(key, x, y, offset) > 0.0, height, 0.0)


def slope(key, x, y, angle_deg, cap, offset) -> jax.Array:
    """A ramp rising at `angle_deg` from a random edge near the leader, capped at `cap`."""
    rise = _edge(key, x, y, offset) * jnp.tan(jnp.deg2rad(angle_deg))
    return jnp.clip(rise, 0.0, cap)


def generate(key: jax.Array, cfg: TerrainConfig, nrow: int, ncol: int, sx: float, sy: float,
             clear_xy: jax.Array | None = None) -> jax.Array:
    """One terrain: heights [nrow, ncol] in metres. Vmappable over `key`.

    The kind is drawn from `cfg.weights`; every kind is computed and one selected, so the
    function has no data-dependent Python branches. `clear_xy` [k, 2] flattens disks of
    `cfg.clear_radius` (follower take-off spots) when the radius is positive.
    """
    x, y = grid(nrow, ncol, sx, sy)
    kk, kb, ks, kl = jax.random.split(key, 4)
    d = cfg.difficulty
    kind = jax.random.choice(kk, len(KINDS), p=jnp.asarray(cfg.weights) / sum(cfg.weights))
    fields = jnp.stack([
        flat(x),
        bumps(kb, x, y, d * cfg.max_bump_height, cfg.n_bumps, cfg.bump_width),
        steps(ks, x, y, d * cfg.max_step_height, cfg.step_offset),
        slope(kl, x, y, d * cfg.max_slope_deg, cfg.max_step_height, cfg.step_offset),
    ])
    heights = fields[kind]
    if clear_xy is not None and cfg.clear_radius > 0:
        d2 = (x[None] - clear_xy[:, 0, None, None]) ** 2 + (y[None] - clear_xy[:, 1, None, None]) ** 2
        heights = jnp.where(jnp.any(d2 < cfg.clear_radius**2, axis=0), 0.0, heights)
    return heights


def to_hfield_data(heights: jax.Array, elevation: float) -> jax.Array:
    """Flatten heights [..., nrow, ncol] (m) into MuJoCo hfield_data [..., nrow*ncol]."""
    return (heights / elevation).reshape(heights.shape[:-2] + (-1,))


def height_at(heights: jax.Array, xy: jax.Array, sx: float, sy: float) -> jax.Array:
    """Bilinear terrain height [...] at points xy [..., 2] (clamped to the field)."""
    nrow, ncol = heights.shape
    u = jnp.clip((xy[..., 0] + sx) / (2 * sx) * (ncol - 1), 0, ncol - 1 - 1e-6)
    v = jnp.clip((xy[..., 1] + sy) / (2 * sy) * (nrow - 1), 0, nrow - 1 - 1e-6)
    j, i = jnp.floor(u).astype(jnp.int32), jnp.floor(v).astype(jnp.int32)
    fu, fv = u - j, v - i
    h00, h01 = heights[i, j], heights[i, j + 1]
    h10, h11 = heights[i + 1, j], heights[i + 1, j + 1]
    return (h00 * (1 - fu) + h01 * fu) * (1 - fv) + (h10 * (1 - fu) + h11 * fu) * fv
