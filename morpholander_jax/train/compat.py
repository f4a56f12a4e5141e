"""jax.device_put_replicated for jax >= 0.10, where it was removed and brax 0.14.2 still calls it.

`install()` adds the replacement to the `jax` namespace only when jax lacks the function; on
jax 0.9.2 (the CPU pin) it changes nothing.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

# brax's pmap axis name (ppo/train.py `_PMAP_AXIS_NAME`). The replicated state then sits on the
# mesh that brax's pmapped epoch returns its outputs on: jax's cache key includes the mesh's
# axis names, and under another name brax compiled its evaluation rollout twice (jax 0.11.2).
AXIS = "i"


def device_put_replicated(x, devices):
    """Stack one copy of every leaf of `x` per device along a new leading axis, that axis
    sharded one slice per device (the layout pmap expects): leaves [d, ...]."""
    devices = list(devices)
    sharding = NamedSharding(Mesh(np.array(devices), (AXIS,)), PartitionSpec(AXIS))
    return jax.tree.map(lambda y: jax.device_put(jnp.stack([jnp.asarray(y)] * len(devices)), sharding), x)


def install(module=jax) -> bool:
    """Provide `module.device_put_replicated` (default: jax's) if missing; True when installed."""
    if hasattr(module, "device_put_replicated"):
        return False
    module.device_put_replicated = device_put_replicated
    return True
