"""The reward: named terms whose weights carry the same names (RewardConfig).

Per follower, summed over the followers:
- the paper's per-step terms: distance -e_d, velocity -e_v (alpha), acceleration -e_a (beta),
  effort -e_u (gamma), proximity +1 while e_d < proximity_radius (xi);
- approach: the follower's closing speed on its landing point, (e_w before the step - e_w
  after) / policy dt, in m/s, where e_w is e_d with the height below the landing point counted
  `below_scale` times (below the pads are the leader's base and legs), capped at
  `approach_speed` and, where `approach_time` > 0, at e_w before the step / approach_time.
  Uncapped it is the difference of the potential -e_w / dt, whose episode sum is fixed by where
  the follower starts and ends: it pays for getting there, not for how long the flight takes,
  and an episode's end by itself (a crash, a time-out) earns nothing. The cap leaves flying
  faster than approach_speed unpaid, so that the follower arrives no faster; the distance cap
  leaves closing faster than the remaining distance allows in approach_time unpaid, so that a
  follower that sets down sliding earns no more than one that settles over the pad first. With
  `approach_split` the horizontal distance and the height difference are two such distances,
  each capped on its own: under one Euclidean e_w a follower 0.3 m above its pad and 7 cm off
  earns the cap by descending alone (closing 7 cm sideways shortens e_w by 8 mm), so it sets
  down where it is; split, lining up pays as much as descending;
- precision: exp(-e_d / precision_radius) per step, steepest at the target;
- tracking: exp(-e_d / tracking_radius) per step while the target is the hover point above the
  pad (`relocated` until the descent, the hold stage): the discount leaves a `relocated`
  follower trailing its gliding pad almost nothing of the landing 2-3 s ahead, and a
  1-cm precision term nothing beyond a few cm, so this pays keeping up within a glide's lag of
  10-20 cm every step. Its schedule is the task's, not the follower's, so hovering longer never
  pays (a wide per-step term while the target is the pad would pay hovering instead of landing);
- landed: 1 once, at the step a follower lands;
- centred: once, at the same step, max(0, 1 - its horizontal offset / centred_radius): every
  centimetre nearer the pad's centre pays the same, so that the touchdown point (the motors stop
  there) is worth aiming;
- pinpoint: once, at the same step, exp(-its horizontal offset / pinpoint_radius): steepest at
  the centre. Settling over the pad costs the discount on everything the landing pays (at 0.99
  a quarter of a second, 12 steps, costs 11 %), while `centred` pays 3.3 per cm of its 6 cm
  radius, so a follower that flies in does not settle first; a 1-cm pinpoint pays most for the
  last centimetre (off by default: at 40 on the GPU it landed farther out, docs/decisions.md);
- separation: per step, -max(0, 1 - d / separation_radius) for each other follower at distance
  d (centres): a cost that rises before two hulls meet, so that the followers, whose paths
  cross, learn to keep apart before the collision ends the episode;
- crashed: -1 once, at the step an episode ends in a crash (a collision of two followers
  included).

A follower's motors are off from its touchdown (envs/landing.py): it earns no per-step term
after that, and its landing pays `landed` once it has rested on the pad for land_hold_s. The
time limit is a truncation (brax bootstraps the value there), not a terminal state, so no term
needs to stand in for the steps an episode does not run.

`reward_terms(weights, cfg, inputs)` takes the weights as a dict (`weights_of(cfg)`); inside a
sweep they are traced per member, and the reward the policy learns from is the sum of the terms
that the environment logs as `reward/<name>`.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from morpholander_jax.envs.config import REWARD_WEIGHTS as WEIGHTS
from morpholander_jax.envs.config import RewardConfig

TERMS = WEIGHTS  # every weight weighs the term of its own name


class RewardInputs(NamedTuple):
    """One step of one world. F followers; true (noiseless) quantities."""
    delta: jax.Array  # [F, 9] landing point state minus follower state after the step: position, velocity, acceleration
    prev_delta: jax.Array  # [F, 3] landing point minus follower position before the step
    action: jax.Array  # [F, 3] velocity set-point, m/s
    pos: jax.Array  # [F, 3] follower positions after the step, world frame
    flying: jax.Array  # [F] 1.0 where the follower had not touched down before this step (motors on)
    landed_now: jax.Array  # [F] 1.0 where the follower landed at this step
    crashed: jax.Array  # [] 1.0 if the episode ends in a crash at this step
    dt: float  # s, policy step
    hover: jax.Array  # [] 1.0 while the followers' target is the hover point above their pads


def _norm(x: jax.Array) -> jax.Array:
    return jnp.linalg.norm(x, axis=-1)


def approach_distance(cfg: RewardConfig, delta: jax.Array) -> jax.Array:
    """e_w [F]: the distance of delta [F, 3] (landing point minus follower) with a height below
    the landing point (delta z > 0) counted below_scale times."""
    dz = jnp.where(delta[:, 2] > 0, cfg.below_scale * delta[:, 2], delta[:, 2])
    return _norm(jnp.concatenate([delta[:, :2], dz[:, None]], axis=-1))


def approach_parts(cfg: RewardConfig, delta: jax.Array) -> jax.Array:
    """[F, P] the distances whose closing speeds the approach term pays, for delta [F, 3]: e_w
    alone (P = 1), or with `approach_split` the horizontal distance and the height difference,
    below counted below_scale times (P = 2)."""
    if not cfg.approach_split:
        return approach_distance(cfg, delta)[:, None]
    dz = jnp.where(delta[:, 2] > 0, cfg.below_scale * delta[:, 2], -delta[:, 2])
    return jnp.stack([_norm(delta[:, :2]), dz], axis=-1)


def crowding(cfg: RewardConfig, pos: jax.Array) -> jax.Array:
    """[F]: per follower, the sum over the others of max(0, 1 - d / separation_radius), d the
    distance of the two centres. pos [F, 3]."""
    d = _norm(pos[:, None, :] - pos[None, :, :])  # [F, F]
    near = jnp.maximum(1.0 - d / cfg.separation_radius, 0.0)
    return jnp.sum(near, axis=1) - 1.0  # without the follower itself (d = 0 there)


def raw_terms(cfg: RewardConfig, x: RewardInputs) -> dict[str, jax.Array]:
    """Each term with its weight at 1, summed over followers: name -> []. Only the radii,
    below_scale, approach_speed, approach_time and approach_split of `cfg` are read here."""
    e_d = _norm(x.delta[:, 0:3])
    horizontal = _norm(x.delta[:, 0:2])
    e_w_before = approach_parts(cfg, x.prev_delta)  # [F, P]
    cap = cfg.approach_speed
    if cfg.approach_time > 0:
        cap = jnp.minimum(cap, e_w_before / cfg.approach_time)
    approach = jnp.minimum((e_w_before - approach_parts(cfg, x.delta[:, 0:3])) / x.dt, cap)
    approach = jnp.sum(approach, axis=-1) if cfg.approach_split else approach[:, 0]
    per_step = {
        "distance": -e_d,
        "velocity": -_norm(x.delta[:, 3:6]),
        "acceleration": -_norm(x.delta[:, 6:9]),
        "effort": -_norm(x.action),
        "proximity": (e_d < cfg.proximity_radius).astype(e_d.dtype),
        "approach": approach,
        "precision": jnp.exp(-e_d / cfg.precision_radius),
        "tracking": x.hover * jnp.exp(-e_d / cfg.tracking_radius),
        "separation": -crowding(cfg, x.pos),
    }
    terms = {name: jnp.sum(x.flying * value) for name, value in per_step.items()}
    terms["landed"] = jnp.sum(x.landed_now)
    terms["centred"] = jnp.sum(x.landed_now * jnp.maximum(1.0 - horizontal / cfg.centred_radius, 0.0))
    terms["pinpoint"] = jnp.sum(x.landed_now * jnp.exp(-horizontal / cfg.pinpoint_radius))
    terms["crashed"] = -x.crashed
    return terms


def reward_terms(weights: dict, cfg: RewardConfig, x: RewardInputs) -> dict[str, jax.Array]:
    """Every weighted term: name -> [] (weights: name -> [] number, may be traced)."""
    return {name: weights[name] * value for name, value in raw_terms(cfg, x).items()}


def weights_of(cfg: RewardConfig) -> dict[str, float]:
    return {w: getattr(cfg, w) for w in WEIGHTS}
