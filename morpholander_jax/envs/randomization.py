"""Per-world domain randomization for brax, and the terrain-id scheme.

`randomization_fn(env)` gives brax's `randomization_fn(model, rng) -> (models, in_axes)`: each world
gets its own terrain (flat for `even` and `relocated`, drawn from system.terrain for `uneven`
and for every third world of `mix`),
follower masses (+- randomize.mass) and rotor lags (+- randomize.motor_tau), kept for the run.

Terrains are numbered: terrain `id` is drawn from PRNGKey(id). Training draws even ids only and
evaluation uses odd ones (`heldout_terrain_ids`), so no evaluated terrain was ever trained on.
"""
from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from morpholander_jax.envs.landing import LandingEnv
from morpholander_jax.envs.scenarios import rough_worlds


def training_terrain_id(key: jax.Array) -> jax.Array:
    """[] int32: an even terrain id drawn from `key`."""
    return 2 * jax.random.randint(key, (), 0, 2 ** 30)


def heldout_terrain_ids(seed: int, n: int) -> np.ndarray:
    """[n] odd terrain ids for evaluation seed `seed` (disjoint from every training id)."""
    return ((2 * (seed * n + np.arange(n)) + 1) % 2 ** 31).astype(np.int32)


def terrain_of(team, tid) -> jax.Array:
    """The terrain heights [nrow, ncol] of terrain id `tid`."""
    return team.terrain_heights(jax.random.PRNGKey(tid))


def randomization_fn(env: LandingEnv, terrain_ids: np.ndarray | None = None) -> Callable:
    """terrain_ids [W]: fixed terrain ids (evaluation); None draws even ids from each world's key."""
    team, cfg = env.team, env.cfg
    ix = team.index
    r = cfg.randomize
    F = ix.n_followers

    def randomize(model, rng: jax.Array):
        """rng [W, 2] -> (model with a world axis on the randomized fields, vmap in_axes)."""
        def one(key, tid, rough):
            k_t, k_m, k_tau = jax.random.split(key, 3)
            tid = training_terrain_id(k_t) if terrain_ids is None else tid
            heights = jnp.where(rough, terrain_of(team, tid), 0.0)
            hfield = team.with_terrain(model, heights).hfield_data
            mass = model.body_mass.at[ix.follower_body].multiply(
                1.0 + jax.random.uniform(k_m, (F,), minval=-r.mass, maxval=r.mass))
            lag = 1.0 + jax.random.uniform(k_tau, (F, 1), minval=-r.motor_tau, maxval=r.motor_tau)
            dynprm = model.actuator_dynprm.at[ix.follower_act, 0].multiply(lag)
            return hfield, mass, dynprm

        ids = jnp.zeros(rng.shape[0], jnp.int32) if terrain_ids is None else jnp.asarray(terrain_ids)
        hfield, mass, dynprm = jax.vmap(one)(rng, ids, jnp.asarray(rough_worlds(cfg, rng.shape[0])))
        batched = model.replace(hfield_data=hfield, body_mass=mass, actuator_dynprm=dynprm)
        axes = jax.tree.map(lambda _: None, model).replace(hfield_data=0, body_mass=0, actuator_dynprm=0)
        return batched, axes

    return randomize
