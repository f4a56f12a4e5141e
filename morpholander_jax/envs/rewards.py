"""The reward: named terms whose weights carry the same names (RewardConfig).

One step's inputs are a `RewardInputs`. The per-step reward is negative far from the pads, so an
episode's end must not pay by itself: a crash costs `crashed` plus the distance cost of the
remaining steps as if the followers stayed where they crashed, and finishing early earns the
proximity bonus of the remaining steps (with `finish_at_rest`, what each follower would earn at
rest where it landed, so precision pays). `precision` rises steeply towards the target
(e-folding `precision_radius`, 1 cm by default).

Every term is linear in the weights (the radii and finish_at_rest are not weights). `_parts`
computes the step's raw quantities once, as (term, weight, coefficient) triples; the terms
(`reward_terms`, logged as `reward/<name>`) and the basis (`reward_basis`: the reward with one
weight at 1 and the others at 0) are both sums over them, so the reward under any weights w is
sum_k w_k * basis_k (`combine`). The environment records the basis, and a sweep trains members
with different weights on one batch of worlds by recombining it (envs/wrappers.py, `Reweighted`).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from morpholander_jax.envs.config import REWARD_WEIGHTS as WEIGHTS
from morpholander_jax.envs.config import RewardConfig

# The logged terms: each weight's own term (`landed` also holds the steps left after every
# follower landed, `crashed` the frozen distance cost of the steps left after a crash).
TERMS = WEIGHTS


class RewardInputs(NamedTuple):
    """One step of one world. F followers."""
    delta: jax.Array  # [F, 9] pad state minus follower state: position, velocity, acceleration
    action: jax.Array  # [F, 3] velocity set-point, m/s
    landed_now: jax.Array  # [F] 1.0 where the follower landed at this step
    crashed: jax.Array  # [] 1.0 if the episode ends in a crash at this step
    finished: jax.Array  # [] 1.0 if every follower is down (the episode ends early)
    remaining: jax.Array  # [] policy steps left to the time limit


def _norm(x: jax.Array) -> jax.Array:
    return jnp.linalg.norm(x, axis=-1)


def _parts(cfg: RewardConfig, x: RewardInputs) -> list[tuple[str, str, jax.Array]]:
    """(term, weight, [F] coefficient): term `t` is the sum of weight * coefficient over its parts."""
    e_d = _norm(x.delta[:, 0:3])
    inside = (e_d < cfg.proximity_radius).astype(e_d.dtype)
    near = jnp.exp(-e_d / cfg.precision_radius)
    after_landing = x.finished * x.remaining  # steps paid at once when every follower is down
    after_crash = x.crashed * x.remaining
    parts = [("distance", "distance", -e_d),
             ("velocity", "velocity", -_norm(x.delta[:, 3:6])),  # the paper's alpha
             ("acceleration", "acceleration", -_norm(x.delta[:, 6:9])),  # beta
             ("effort", "effort", -_norm(x.action)),  # gamma
             ("proximity", "proximity", inside),  # xi
             ("precision", "precision", near),
             ("landed", "landed", x.landed_now),
             ("crashed", "crashed", jnp.full_like(e_d, -x.crashed / e_d.shape[0])),
             ("crashed", "distance", -after_crash * e_d)]
    if cfg.finish_at_rest:  # static: chosen when the step is traced
        parts += [("landed", "proximity", after_landing * inside), ("landed", "precision", after_landing * near),
                  ("landed", "distance", -after_landing * e_d)]
    else:
        parts.append(("landed", "proximity", jnp.full_like(e_d, after_landing)))
    return parts


def terms_and_basis(cfg: RewardConfig, x: RewardInputs) -> tuple[dict[str, jax.Array], dict[str, jax.Array]]:
    """(term name -> [] weighted term summed over followers, weight name -> [] basis), from one
    evaluation of the raw quantities."""
    terms = {t: jnp.zeros(()) for t in TERMS}
    basis = {w: jnp.zeros(()) for w in WEIGHTS}
    for term, weight, coef in _parts(cfg, x):
        total = jnp.sum(coef)
        terms[term] = terms[term] + getattr(cfg, weight) * total
        basis[weight] = basis[weight] + total
    return terms, basis


def reward_terms(cfg: RewardConfig, x: RewardInputs) -> dict[str, jax.Array]:
    """Every term summed over followers: name -> []."""
    return terms_and_basis(cfg, x)[0]


def reward_basis(cfg: RewardConfig, x: RewardInputs) -> dict[str, jax.Array]:
    """Weight name -> [] reward with that weight 1 and every other weight 0 (radii kept)."""
    return terms_and_basis(cfg, x)[1]


def weights_of(cfg: RewardConfig) -> dict[str, float]:
    return {w: getattr(cfg, w) for w in WEIGHTS}


def combine(weights: dict, basis: dict) -> jax.Array:
    """sum_k weights[k] * basis[k]; weights may be traced (one member of a sweep)."""
    return sum(weights[w] * basis[w] for w in WEIGHTS)
