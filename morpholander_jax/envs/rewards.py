"""Reward terms, each a named function of the per-follower errors; the reward is their sum.

Shapes: delta [F, 9] (pad state minus follower state: position, velocity, acceleration),
action [F, 3] (velocity set-point, m/s), landed_now [F], crashed [] and finished [] (every
follower down, the episode ends) as 0/1 floats, remaining [] policy steps left to the time limit.

The per-step reward is negative far from the pads, so an episode's end must not pay by itself:
a crash costs `crashed` plus the distance cost of the remaining steps as if the followers stayed
where they crashed, and finishing early earns the xi bonus of the remaining steps (with
`finish_at_rest`, what each follower would earn at rest where it landed, so precision pays).
`precision` rises steeply towards the target (e-folding `precision_radius`, 1 cm by default).
Each term returns [F] (already weighted and signed); `reward_terms` returns them by name, and the
environment logs every one as `reward/<name>` summed over followers.

Every term is linear in the weights of WEIGHTS (the radii and finish_at_rest are not weights), so the
reward under any weights w is sum_k w_k * basis_k with `reward_basis` (each weight alone at 1).
The environment records the basis, and a sweep trains members with different weights on one
batch of worlds by recombining it (envs/wrappers.py, `Reweighted`).
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from morpholander_jax.envs.config import REWARD_WEIGHTS as WEIGHTS
from morpholander_jax.envs.config import RewardConfig


def _norm(x: jax.Array) -> jax.Array:
    return jnp.linalg.norm(x, axis=-1)


def distance(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    return -cfg.distance * _norm(delta[:, 0:3])


def velocity(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    return -cfg.alpha * _norm(delta[:, 3:6])


def acceleration(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    return -cfg.beta * _norm(delta[:, 6:9])


def effort(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    return -cfg.gamma * _norm(action)


def proximity(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    """The paper's xi: a bonus while the follower is within xi_radius of its target."""
    return cfg.xi * (_norm(delta[:, 0:3]) < cfg.xi_radius).astype(jnp.float32)


def precision(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    """precision * exp(-e_d / precision_radius): steepest at the target, so that millimetres pay
    where xi is flat (inside xi_radius) and the distance cost hardly differs."""
    return cfg.precision * jnp.exp(-_norm(delta[:, 0:3]) / cfg.precision_radius)


def landed(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    if cfg.finish_at_rest:  # static: chosen when the step is traced
        args = (cfg, delta, action, landed_now, crashed, finished, remaining)
        per_step = proximity(*args) + precision(*args) + distance(*args)
    else:
        per_step = cfg.xi
    return cfg.landed * landed_now + finished * remaining * per_step


def crashed(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining):
    at_rest = distance(cfg, delta, action, landed_now, crashed, finished, remaining)
    return -crashed * (cfg.crashed / delta.shape[0] - remaining * at_rest)


TERMS = {f.__name__: f for f in (distance, velocity, acceleration, effort, proximity, precision, landed, crashed)}


def reward_terms(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining) -> dict[str, jax.Array]:
    """Every term summed over followers: name -> scalar."""
    return {name: jnp.sum(fn(cfg, delta, action, landed_now, crashed, finished, remaining))
            for name, fn in TERMS.items()}


def weights_of(cfg: RewardConfig) -> dict[str, float]:
    return {w: getattr(cfg, w) for w in WEIGHTS}


def reward_basis(cfg: RewardConfig, delta, action, landed_now, crashed, finished, remaining) -> dict[str, jax.Array]:
    """Weight name -> [] reward with that weight 1 and every other weight 0 (radii kept)."""
    zero = dataclasses.replace(cfg, **{w: 0.0 for w in WEIGHTS})
    return {w: sum(reward_terms(dataclasses.replace(zero, **{w: 1.0}), delta, action, landed_now, crashed,
                                finished, remaining).values()) for w in WEIGHTS}


def combine(weights: dict, basis: dict) -> jax.Array:
    """sum_k weights[k] * basis[k]; weights may be traced (one member of a sweep)."""
    return sum(weights[w] * basis[w] for w in WEIGHTS)
