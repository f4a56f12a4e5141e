"""Devices of a run: several hosts joined by `jax.distributed`, one mesh axis over all devices.

The trainer shards the world axis over the mesh axis WORLDS: each device steps num_envs / D
worlds, takes batch_size / D samples of every minibatch and evaluates num_eval_envs / D worlds;
gradients and normaliser statistics are averaged over the axis.
"""
from __future__ import annotations

import pathlib

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from morpholander_jax.train.config import TrainConfig

WORLDS = "worlds"


def init_distributed(cfg: TrainConfig) -> None:
    """Join the multi-host run (distributed.enabled); must come before any other jax call."""
    d = cfg.distributed
    if d.enabled and not jax.distributed.is_initialized():
        jax.distributed.initialize(coordinator_address=d.coordinator_address, num_processes=d.num_processes,
                                   process_id=d.process_id)


def local_devices_used(cfg: TrainConfig) -> int:
    """ppo.max_devices_per_host, or with 0 the most local devices (at most all) over which, on
    every host, the worlds and batches split evenly."""
    n = jax.local_device_count()
    if cfg.ppo.max_devices_per_host:
        return min(n, cfg.ppo.max_devices_per_host)
    sizes = (cfg.ppo.num_envs, cfg.ppo.batch_size, cfg.ppo.num_eval_envs)
    return max(d for d in range(1, n + 1) if all(v % (d * jax.process_count()) == 0 for v in sizes))


def check_devices(cfg: TrainConfig) -> int:
    """Local devices in use (ValueError unless worlds and batches split evenly over all of them)."""
    n = local_devices_used(cfg)
    total = n * jax.process_count()
    for key in ("num_envs", "batch_size", "num_eval_envs"):
        value = getattr(cfg.ppo, key)
        if value % total:
            raise ValueError(f"ppo.{key} = {value} must be a multiple of the {total} devices in use "
                             f"({n} per host x {jax.process_count()} hosts)")
    return n


def mesh(cfg: TrainConfig) -> Mesh:
    """The 1-D mesh WORLDS over the first `local_devices_used` devices of every process."""
    n = local_devices_used(cfg)
    devices = [d for p in range(jax.process_count())
               for d in [x for x in jax.devices() if x.process_index == p][:n]]
    return Mesh(np.array(devices), (WORLDS,))


def replicated(m: Mesh) -> NamedSharding:
    return NamedSharding(m, PartitionSpec())


def worlds_sharded(m: Mesh) -> NamedSharding:
    """Leaves [K, W, ...]: members whole, worlds split over the mesh."""
    return NamedSharding(m, PartitionSpec(None, WORLDS))


def laid_out(tree, sharding: NamedSharding):
    """`tree`'s leaves placed by `sharding`, an empty leaf replicated, as the programs lay out
    their empty outputs (and so expect them back)."""
    return jax.tree.map(lambda x: jax.device_put(x, sharding if x.size else replicated(sharding.mesh)), tree)


def process_folder(out: pathlib.Path) -> pathlib.Path:
    """Process 0 of a multi-host run writes the run folder; process i > 0 its own `process_i/`."""
    i = jax.process_index()
    return out if i == 0 else out / f"process_{i}"
