"""Access to brax PPO's full TrainingState (optimizer state and step count included).

brax 0.14.2's `ppo.train` keeps its TrainingState local and can only restore network
parameters. Every training epoch passes the state through the module function
`_strip_weak_type`, before (with the env state) and after (with the metrics). `StateHook`
wraps that one function for the duration of a `ppo.train` call to
  * record the latest state (for checkpoints written from `policy_params_fn`), and
  * swap the freshly initialised state for a restored one on the first epoch (resume, and the
    hand-over between curriculum stages).
A test fails if brax stops calling the hook (`hook.calls` stays 0).
"""
from __future__ import annotations

import contextlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from brax.training.agents.ppo import train as ppo_train

TrainingState = ppo_train.TrainingState


def unreplicate(tree):
    """The first device's copy of a pmapped pytree (leaves [devices, ...] -> [...]), on the host."""
    return jax.tree.map(lambda x: np.asarray(jax.device_get(x.addressable_shards[0].data)[0]), tree)


def replicate_like(tree, like):
    """`tree` (unreplicated) laid out as `like` (pmapped: same devices and shardings)."""
    return jax.tree.map(lambda x, ref: jax.device_put(jnp.broadcast_to(jnp.asarray(x, ref.dtype), ref.shape),
                                                      ref.sharding), tree, like)


class StateHook:
    def __init__(self):
        self.latest = None  # replicated TrainingState after the most recent epoch
        self.restore: Callable | None = None  # template (unreplicated TrainingState) -> state to use
        self.calls = 0

    def _wrap(self, original):
        def hooked(tree):
            out = original(tree)
            if isinstance(out, tuple) and out and isinstance(out[0], TrainingState):
                ts = out[0]
                if self.restore is not None:
                    restore, self.restore = self.restore, None
                    ts = replicate_like(restore(unreplicate(ts)), ts)
                    out = (ts,) + tuple(out[1:])
                self.latest = ts
                self.calls += 1
            return out
        return hooked

    @contextlib.contextmanager
    def installed(self):
        original = ppo_train._strip_weak_type
        ppo_train._strip_weak_type = self._wrap(original)
        try:
            yield self
        finally:
            ppo_train._strip_weak_type = original

    def latest_host(self):
        """The latest TrainingState, unreplicated, as numpy arrays."""
        return None if self.latest is None else unreplicate(self.latest)


def env_steps(ts) -> int:
    """brax's UInt64 step counter as an int."""
    return (int(ts.env_steps.hi) << 32) + int(ts.env_steps.lo)
