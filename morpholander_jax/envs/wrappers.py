"""The training wrapper stack for brax.

`wrap_for_training` is brax's `envs.training.wrap` with one change: a finished episode restarts
from a fresh `reset` (new start positions, leader pose, noise), drawn into a pool that the
trainer refreshes once per unroll (`FreshResetWrapper.refresh`), where brax's AutoResetWrapper replays each
world's first state forever. A sweep member's reward weights are the env's own
(`LandingEnv.with_reward_weights`), so episode sums and logged terms use them too. Per-world
randomization (the `randomization_fn` it takes) is randomization.py's.
"""
from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper
from brax.envs.wrappers.training import DomainRandomizationVmapWrapper, EpisodeWrapper, VmapWrapper

from morpholander_jax.envs.landing import LandingEnv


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
