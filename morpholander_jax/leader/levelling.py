"""The paper's Algorithm 1: load-feedback levelling of the four legs.

Every `sample_period` s each leg's shoulder load F~ (servo torque as % of stall, positive when
the leg pushes its foot down, i.e. carries weight) is sampled; F is the mean of the samples of
the last `window` s. If raise_band[0] <= F <= raise_band[1] the leg's set-point x rises by
`raise_step` (clamped at x_max); if lower_band[0] <= F <= lower_band[1] it falls by `lower_step`
(clamped at 0). x in [0, x_max] lifts the foot by 0..`max_lift` m along a vertical line (in the
base frame) through inverse kinematics. All legs and worlds run the same arithmetic: sampling
ticks are selected with `jnp.where`, never with Python branches.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from morpholander_jax.config import require
from morpholander_jax.leader.kinematics import LegGeometry, leg_ik


@dataclasses.dataclass(frozen=True)
class LevellingConfig:
    enabled: bool = True
    start_time: float = 1.0  # s after reset: let the touchdown transient settle first
    # Decide only while the leader is still: every base and leg velocity below this (m/s, rad/s).
    # An addition to the paper's rule (its 0.15 s mean is meant to filter motion, but in MJX the
    # load transients after a 1 cm raise still land other legs in the raise band). <= 0: off,
    # the literal Algorithm 1.
    still_speed: float = 0.02
    # Decide only while the base tilts more than this (deg); <= 0: off. Also an addition, for the
    # model, not the physics engine: a level leader stands at 3.5-4.5 % load a leg, just under the
    # raise band's 5 %, so a touchdown (the relocated scenario's leader halting) puts all four
    # legs in the band at once, and each 1 cm raise sets the base down again at about 10 %: with
    # the gate off a level leader raises every foot to x_max and sinks 10 cm, in MJX and in C
    # MuJoCo alike (the same set-points after the relocated glide on flat ground).
    tilt_gate: float = 0.5
    # Trial and revert (default off: Algorithm 1 as above). On a rough terrain the leader mostly
    # balances on one diagonal pair of feet (its centre of mass lies on that diagonal), both read
    # the raise band and the other pair the lower band, so Algorithm 1 moves two to four legs by
    # 0.5-1 cm at once, far more than the mm the feet mismatch: the base flips onto the other
    # diagonal and the set-points climb without levelling. With `tilt_revert` on, a decision
    # moves at most one leg: the one Algorithm 1 would move whose load lies deepest in its band
    # (a raise before a lowering at equal depth); the next decision (still and tilted, as
    # every decision) keeps the move if the tilt fell by more than `revert_margin` deg, which
    # lifts every bar, and otherwise undoes it and bars that leg's move in that direction. When
    # no move is left the leader has settled.
    tilt_revert: bool = False
    revert_margin: float = 0.05  # deg, >= 0
    sample_period: float = 0.05  # s (paper: load read every 0.05 s)
    window: float = 0.15  # s (paper: averaged over the last 0.15 s)
    raise_band: tuple[float, float] = (5.0, 15.0)  # % of stall torque
    raise_step: float = 10.0
    lower_band: tuple[float, float] = (-9.0, -4.0)
    lower_step: float = 5.0
    x_max: float = 100.0
    max_lift: float = 0.10  # m at x = x_max (paper: 10 cm in 100 segments)
    foot_offset: float = 0.035  # m, foot centre outside the shoulder axis (radial)
    stance_depth: float = 0.16  # m, foot centre below the shoulder axis at x = 0

    def validate(self):
        require(self.start_time >= 0, "start_time", f"must be >= 0, got {self.start_time}")
        require(self.sample_period > 0, "sample_period", f"must be > 0, got {self.sample_period}")
        require(self.window >= self.sample_period, "window", "must be >= sample_period")
        require(self.raise_band[0] <= self.raise_band[1], "raise_band", "needs low <= high")
        require(self.lower_band[0] <= self.lower_band[1], "lower_band", "needs low <= high")
        require(self.revert_margin >= 0, "revert_margin", f"must be >= 0, got {self.revert_margin}")
        require(self.x_max > 0 and self.max_lift >= 0, "x_max", "x_max must be > 0 and max_lift >= 0")
        require(self.stance_depth > self.max_lift, "stance_depth", "must exceed max_lift")

    def window_samples(self) -> int:
        return max(1, round(self.window / self.sample_period))

    def sample_ticks(self, physics_hz: int) -> int:
        ticks = self.sample_period * physics_hz
        require(abs(ticks - round(ticks)) < 1e-9 and round(ticks) >= 1, "sample_period",
                f"{self.sample_period} s is not a whole number of {physics_hz} Hz physics ticks")
        return round(ticks)


@struct.dataclass
class LevellingState:
    x: jax.Array  # [4] set-points in [0, x_max]
    samples: jax.Array  # [4, window_samples] last load samples, % of stall
    tick: jax.Array  # int32 physics ticks since reset
    # tilt_revert's memory (unused while it is off)
    last: jax.Array  # [4] the pending move of each leg (at most one nonzero), in segments
    ref_tilt: jax.Array  # [] tilt (rad) before the pending move
    barred: jax.Array  # [4, 2] bool: moves (raise, lower) undone since the last kept move


def init_levelling(cfg: LevellingConfig, x0: float = 0.0) -> LevellingState:
    return LevellingState(
        x=jnp.full((4,), x0, jnp.float32),
        samples=jnp.zeros((4, cfg.window_samples()), jnp.float32),
        tick=jnp.zeros((), jnp.int32),
        last=jnp.zeros((4,), jnp.float32),
        ref_tilt=jnp.zeros((), jnp.float32),
        barred=jnp.zeros((4, 2), bool),
    )


def shoulder_load(actuator_force: jax.Array, stall_torque: jax.Array) -> jax.Array:
    """Load in % of stall, positive when the shoulder pushes the foot down.

    The shoulder axis is u x w, so the ground lifting the foot is a positive joint torque and the
    servo holds it with a negative one; hence the minus sign.
    """
    return -100.0 * actuator_force / stall_torque


def in_bands(cfg: LevellingConfig, load: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Algorithm 1's reading of the mean load F [4]: (raise [4], lower [4]) bool, each leg's load
    within the raise band or the lower band."""
    return ((load >= cfg.raise_band[0]) & (load <= cfg.raise_band[1]),
            (load >= cfg.lower_band[0]) & (load <= cfg.lower_band[1]))


def update_setpoint(cfg: LevellingConfig, x: jax.Array, load: jax.Array) -> jax.Array:
    """One Algorithm-1 decision for each leg: x [4], mean load F [4] -> new x [4]."""
    up, down = in_bands(cfg, load)
    x = jnp.where(up, jnp.minimum(x + cfg.raise_step, cfg.x_max), x)
    return jnp.where(down, jnp.maximum(x - cfg.lower_step, 0.0), x)


def levelling_step(cfg: LevellingConfig, physics_hz: int, state: LevellingState, load: jax.Array,
                   speed=0.0, tilt=math.inf) -> LevellingState:
    """Advance one physics tick; on sampling ticks record `load` [4] and apply Algorithm 1.

    Decisions start `start_time` after reset and, when `still_speed` > 0, are skipped while
    `speed` (the largest base or leg velocity) exceeds it, and, when `tilt_gate` > 0, while the
    base's `tilt` (rad) is at most tilt_gate; loads are recorded from the first tick.
    """
    still = (cfg.still_speed <= 0) | (speed < cfg.still_speed)
    tilted = (cfg.tilt_gate <= 0) | (tilt > math.radians(cfg.tilt_gate))
    sample_ticks = cfg.sample_ticks(physics_hz)
    active = state.tick >= round(cfg.start_time * physics_hz)
    sample = (state.tick % sample_ticks) == 0
    samples = jnp.where(sample, jnp.concatenate([state.samples[:, 1:], load[:, None]], axis=1), state.samples)
    filled = jnp.minimum(state.tick // sample_ticks + 1, samples.shape[1])
    # Average only the samples taken so far, so the first decisions see real loads, not zeros.
    mask = jnp.arange(samples.shape[1]) >= samples.shape[1] - filled
    mean = jnp.sum(jnp.where(mask, samples, 0.0), axis=1) / filled
    decide = sample & active & still & tilted & cfg.enabled
    if not cfg.tilt_revert:
        x = jnp.where(decide, update_setpoint(cfg, state.x, mean), state.x)
        return state.replace(x=x, samples=samples, tick=state.tick + 1)
    decided = revert_decision(cfg, state, mean, jnp.asarray(tilt, jnp.float32))
    x, last, ref_tilt, barred = (jnp.where(decide, new, old) for new, old in
                                 zip(decided, (state.x, state.last, state.ref_tilt, state.barred)))
    return state.replace(x=x, samples=samples, tick=state.tick + 1, last=last, ref_tilt=ref_tilt, barred=barred)


def revert_decision(cfg: LevellingConfig, state: LevellingState, load: jax.Array, tilt: jax.Array):
    """One tilt_revert decision: judge the pending move, or make one single-leg Algorithm-1 move.
    Returns (x, last, ref_tilt, barred)."""
    pending = jnp.any(state.last != 0)
    # judge: keep (the tilt fell: lift every bar) or undo (bar that leg's move in that direction)
    undo = pending & ~(tilt < state.ref_tilt - math.radians(cfg.revert_margin))
    judged_x = jnp.where(undo, state.x - state.last, state.x)
    judged_bar = jnp.where(undo, state.barred | jnp.stack([state.last > 0, state.last < 0], axis=-1), False)
    # move: Algorithm 1's candidates, deepest in band first
    up, down = in_bands(cfg, load)
    up = up & (state.x < cfg.x_max) & ~state.barred[:, 0]
    down = down & (state.x > 0) & ~state.barred[:, 1]
    depth_up = jnp.where(up, load - cfg.raise_band[0], -jnp.inf)
    depth_down = jnp.where(down, cfg.lower_band[1] - load, -jnp.inf)
    depth = jnp.concatenate([depth_up, depth_down])  # [8]
    best = jnp.argmax(depth)
    any_move = jnp.isfinite(depth[best])
    leg = best % 4
    step = jnp.where(best < 4, jnp.minimum(cfg.raise_step, cfg.x_max - state.x[leg]),
                     -jnp.minimum(cfg.lower_step, state.x[leg]))
    move = jnp.where(any_move & (jnp.arange(4) == leg), step, 0.0)
    x = jnp.where(pending, judged_x, state.x + move)
    last = jnp.where(pending, jnp.zeros_like(state.last), move)
    ref_tilt = jnp.where(pending, state.ref_tilt, tilt)
    barred = jnp.where(pending, judged_bar, state.barred)
    return x, last, ref_tilt, barred


def foot_lift(cfg: LevellingConfig, x: jax.Array) -> jax.Array:
    """Set-points x [..., 4] (segments, 0..x_max) as foot lifts (m)."""
    return x / cfg.x_max * cfg.max_lift


def leg_targets(cfg: LevellingConfig, geom: LegGeometry, x: jax.Array) -> jax.Array:
    """Joint targets [4, 3] (shoulder, hip, knee) that lift each foot by x/x_max * max_lift."""
    lift = foot_lift(cfg, x)
    q_shoulder, q_knee = leg_ik(geom, jnp.full_like(lift, cfg.foot_offset), -cfg.stance_depth + lift)
    return jnp.stack([q_shoulder, jnp.zeros_like(lift), q_knee], axis=-1)
