"""Per-world domain randomization and the training wrapper stack for brax.

`randomization_fn(env)` gives brax's `randomization_fn(model, rng) -> (models, in_axes)`: each world
gets its own terrain (flat for `even` and `relocated`, drawn from system.terrain for `uneven`
and for every third world of `mix`),
follower masses (+- randomize.mass) and rotor lags (+- randomize.motor_tau), kept for the run.

Terrains are numbered: terrain `id` is drawn from PRNGKey(id). Training draws even ids only and
evaluation uses odd ones (`heldout_terrain_ids`), so no evaluated terrain was ever trained on.

`wrap_for_training` is brax's `envs.training.wrap` with one change: a finished episode restarts
from a fresh `reset` (new start positions, leader pose, noise), drawn into a pool that the
trainer refreshes once per unroll (`FreshResetWrapper.refresh`), where brax's AutoResetWrapper replays each
world's first state forever. A sweep member's reward weights are the env's own
(`LandingEnv.with_reward_weights`), so episode sums and logged terms use them too.
"""
from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State, Wrapper
from brax.envs.wrappers.training import DomainRandomizationVmapWrapper, EpisodeWrapper, VmapWrapper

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


class FreshResetWrapper(Wrapper):
    """Auto-reset finished worlds with fresh starts from a pool, not a replay of the first state.

    The pool (`info['fresh']`) holds one fresh reset per world, drawn by `reset_fn(new keys)`; a
    world that finishes takes its pool entry. `refresh(state)` draws a new pool (a reset of every
    world: 3 % of an env step on 2 CPU cores, docs/performance.md); the trainer refreshes once
    per unroll. A world that finishes twice between two refreshes starts from the same pool
    entry again.
    """

    def __init__(self, env, reset_fn: Callable[[jax.Array], State]):
        super().__init__(env)
        self._reset_fn = reset_fn

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        state.info["reset_rng"] = jax.vmap(lambda k: jax.random.fold_in(k, 1))(rng)
        return self.refresh(state)

    def refresh(self, state: State) -> State:
        """`state` with a new pool of fresh starts (and each world's reset key advanced)."""
        keys = jax.vmap(jax.random.split)(state.info["reset_rng"])
        fresh = self._reset_fn(keys[:, 1])
        info = dict(state.info, reset_rng=keys[:, 0],
                    fresh={"pipeline_state": fresh.pipeline_state, "obs": fresh.obs, "info": fresh.info})
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
            state.info.update(steps=steps)
        state = state.replace(done=jnp.zeros_like(state.done))
        state = self.env.step(state, action)
        fresh = state.info["fresh"]

        def pick(new, old):
            done = jnp.reshape(state.done, state.done.shape + (1,) * (old.ndim - state.done.ndim))
            return jnp.where(done, new, old)

        info = dict(state.info)
        for k, v in fresh["info"].items():
            info[k] = jax.tree.map(pick, v, state.info[k])
        return state.replace(pipeline_state=jax.tree.map(pick, fresh["pipeline_state"], state.pipeline_state),
                             obs=jax.tree.map(pick, fresh["obs"], state.obs), info=info)


def wrap_for_training(env: LandingEnv, episode_length: int = 400, action_repeat: int = 1,
                      randomization_fn: Callable | None = None) -> Wrapper:
    """brax's training wrap (vmap or domain randomization, episode counter) with fresh resets."""
    if randomization_fn is None:
        batched = VmapWrapper(env)
    else:
        batched = DomainRandomizationVmapWrapper(env, randomization_fn)
    return FreshResetWrapper(EpisodeWrapper(batched, episode_length, action_repeat), batched.reset)
