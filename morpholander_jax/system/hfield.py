"""The scene's terrain as the team holds it: one heightfield in the model, drawn from
system.terrain, written into a model (one world, or a batch with a world axis) and read back."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from morpholander_jax.sim import terrain
from morpholander_jax.sim.terrain import TerrainConfig


class HeightField:
    """Team's terrain part: where the heightfield lies in `hfield_data`, its grid and extent."""

    def _init_hfield(self, mj: mujoco.MjModel, hf: int):
        self.hfield_shape = (int(mj.hfield_nrow[hf]), int(mj.hfield_ncol[hf]))
        self._hfield_adr = int(mj.hfield_adr[hf])
        self.hfield_size = tuple(float(v) for v in mj.hfield_size[hf])  # sx, sy, elevation, base

    def terrain_heights(self, key: jax.Array, cfg: TerrainConfig | None = None) -> jax.Array:
        """One random terrain [nrow, ncol] (m) drawn from the configured distribution."""
        sx, sy, _, _ = self.hfield_size
        return terrain.generate(key, cfg or self.cfg.terrain, *self.hfield_shape, sx, sy)

    def with_terrain(self, model: mjx.Model, heights: jax.Array) -> mjx.Model:
        """`model` with its hfield replaced by `heights` [nrow, ncol] (vmappable)."""
        data = terrain.to_hfield_data(heights, self.hfield_size[2])
        adr = self._hfield_adr
        return model.replace(hfield_data=model.hfield_data.at[adr:adr + data.shape[-1]].set(data))

    def with_terrains(self, model: mjx.Model, heights: jax.Array) -> tuple[mjx.Model, mjx.Model]:
        """A model batched over worlds by terrain only, and its vmap in_axes.

        heights [W, nrow, ncol]; only `hfield_data` gets a world axis, the rest is shared.
        """
        data = terrain.to_hfield_data(heights, self.hfield_size[2])
        adr = self._hfield_adr
        batched = jnp.broadcast_to(model.hfield_data, (heights.shape[0],) + model.hfield_data.shape)
        batched = batched.at[:, adr:adr + data.shape[-1]].set(data)
        axes = jax.tree.map(lambda _: None, model).replace(hfield_data=0)
        return model.replace(hfield_data=batched), axes

    def heights_of(self, model: mjx.Model) -> jax.Array:
        """The terrain heights [nrow, ncol] (m) stored in `model`'s hfield."""
        n = self.hfield_shape[0] * self.hfield_shape[1]
        adr = self._hfield_adr
        return model.hfield_data[adr:adr + n].reshape(self.hfield_shape) * self.hfield_size[2]
