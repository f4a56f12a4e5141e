"""Access to brax PPO's full TrainingState (optimizer state and step count included).

brax 0.14.2's `ppo.train` keeps its TrainingState local and can only restore network
parameters. Every training epoch passes the state through the module function
`_strip_weak_type`, before (with the env state) and after (with the metrics). `StateHook`
wraps that one function for the duration of a `ppo.train` call to
  * record the latest state (for checkpoints written from `policy_params_fn`), and
  * swap the freshly initialised state for a restored one on the first epoch (resume, and the
    hand-over between curriculum stages), and
  * give the epoch's inputs one layout. The first epoch's inputs come from
    `jax.device_put_replicated` (or `compat`), later ones from the pmapped epoch itself: the same
    devices, but meshes with different axis names, and jax's cache key includes the name, so brax
    compiled its training epoch twice (measured on CPU: 38 s, then 49 s again for epoch two).
For the same reason it also places brax's evaluator's first (donated) rollout state on the
device, as every later one is: it starts uncommitted, and the evaluation rollout compiled twice.
A test fails if brax stops calling the hook (`hook.calls` stays 0).
"""
from __future__ import annotations

import contextlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from brax.training import acting
from brax.training.agents.ppo import train as ppo_train
from jax.sharding import Mesh, NamedSharding, PartitionSpec

TrainingState = ppo_train.TrainingState


def unreplicate(tree):
    """The first device's copy of a pmapped pytree (leaves [devices, ...] -> [...]), on the host."""
    return jax.tree.map(lambda x: np.asarray(jax.device_get(x.addressable_shards[0].data)[0]), tree)


def replicate_like(tree, like):
    """`tree` (unreplicated) laid out as `like` (pmapped: same devices and shardings)."""
    return jax.tree.map(lambda x, ref: jax.device_put(jnp.broadcast_to(jnp.asarray(x, ref.dtype), ref.shape),
                                                      ref.sharding), tree, like)


def pmap_layout(tree, axis: str = ppo_train._PMAP_AXIS_NAME):
    """`tree` with every leaf that is split one slice per device along a 1-D mesh moved onto the
    same devices under the mesh axis name `axis` (brax's pmap axis, which its outputs carry);
    other leaves as they are. Renaming only: no leaf changes devices or values."""
    def one(x):
        s = getattr(x, "sharding", None)
        if not (isinstance(s, NamedSharding) and len(s.mesh.axis_names) == 1 and s.mesh.axis_names[0] != axis
                and s.spec == PartitionSpec(s.mesh.axis_names[0])):
            return x
        return jax.device_put(x, NamedSharding(Mesh(s.mesh.devices, (axis,)), PartitionSpec(axis)))
    return jax.tree.map(one, tree)


class StateHook:
    def __init__(self):
        self.latest = None  # replicated TrainingState after the most recent epoch
        self.restore: Callable | None = None  # template (unreplicated TrainingState) -> state to use
        self.calls = 0

    def _wrap(self, original):
        def hooked(tree):
            out = original(tree)
            if isinstance(out, tuple) and out and isinstance(out[0], TrainingState):
                if self.restore is not None:
                    restore, self.restore = self.restore, None
                    out = (replicate_like(restore(unreplicate(out[0])), out[0]),) + out[1:]
                out = pmap_layout(out[:2]) + out[2:]
                self.latest = out[0]
                self.calls += 1
            return out
        return hooked

    @contextlib.contextmanager
    def installed(self):
        original, evaluator_init = ppo_train._strip_weak_type, acting.Evaluator.__init__

        def committed_evaluator(evaluator, *args, **kwargs):
            evaluator_init(evaluator, *args, **kwargs)
            evaluator._eval_state_to_donate = jax.device_put(evaluator._eval_state_to_donate, jax.local_devices()[0])

        ppo_train._strip_weak_type, acting.Evaluator.__init__ = self._wrap(original), committed_evaluator
        try:
            yield self
        finally:
            ppo_train._strip_weak_type, acting.Evaluator.__init__ = original, evaluator_init

    def latest_host(self):
        """The latest TrainingState, unreplicated, as numpy arrays."""
        return None if self.latest is None else unreplicate(self.latest)


def env_steps(ts) -> int:
    """brax's UInt64 step counter as an int."""
    return (int(ts.env_steps.hi) << 32) + int(ts.env_steps.lo)
