"""Firmware PID (`pid.c` pidUpdate) and second-order low-pass (`filter.c` lpf2p) in JAX.

One call updates a vector of independent axes: gains are given per axis (a tuple of
`PIDGains`) and become constant per-axis vectors, so e.g. roll/pitch/yaw run as one [3] update.
State arrays are shaped like the axis value; any leading batch axes come from vmap or
broadcasting, never from the gains.
"""
from __future__ import annotations

import math
from typing import Sequence, Union

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from .config import PIDGains

GainsLike = Union[PIDGains, Sequence[PIDGains]]


@flax.struct.dataclass
class PIDState:
    """Per-axis PID memory; every field shaped like the axis value, e.g. [3] or [..., 3].

    integ: integral of error*dt (pid->integ); prev_measured: last measurement (pid->prevMeasured);
    d1, d2: lpf2p delay elements of the derivative filter (unused when the filter is off).
    """

    integ: jax.Array
    prev_measured: jax.Array
    d1: jax.Array
    d2: jax.Array


def pid_init(measured=0.0, integ=0.0) -> PIDState:
    """State after firmware pidReset, optionally pre-loaded.

    measured: initial prev_measured. Firmware resets it to 0; pass the current measurement to
      start from a steady state without a derivative kick on the first update.
    integ: initial integrator (e.g. a hover warm start).
    Shapes broadcast together; the result is float32.
    """
    measured = jnp.asarray(measured, jnp.float32)
    integ = jnp.asarray(integ, jnp.float32)
    shape = jnp.broadcast_shapes(measured.shape, integ.shape)
    zeros = jnp.zeros(shape, jnp.float32)
    return PIDState(
        integ=jnp.broadcast_to(integ, shape),
        prev_measured=jnp.broadcast_to(measured, shape),
        d1=zeros,
        d2=zeros,
    )


def lpf2p_coeffs(sample_hz: float, cutoff_hz: float) -> tuple[float, float, float, float, float]:
    """(b0, b1, b2, a1, a2) of filter.c lpf2pSetCutoffFreq: Butterworth biquad via bilinear
    transform with prewarping (ohm = tan(pi * fc / fs))."""
    ohm = math.tan(math.pi * cutoff_hz / sample_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    a1 = 2.0 * (ohm * ohm - 1.0) / c
    a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
    return b0, 2.0 * b0, b0, a1, a2


def lpf2p_apply(coeffs, d1, d2, sample):
    """filter.c lpf2pApply, direct form II. Returns (output, new_d1, new_d2); shapes of sample."""
    b0, b1, b2, a1, a2 = coeffs
    d0 = sample - d1 * a1 - d2 * a2
    # Firmware: a non-finite delay element is replaced by the sample so NaN/inf can't latch.
    d0 = jnp.where(jnp.isfinite(d0), d0, sample)
    out = d0 * b0 + d1 * b1 + d2 * b2
    return out, d0, d1


def _per_axis(gains: GainsLike, field: str) -> np.ndarray:
    """Field of each axis as a float64 array: 0-d for a single PIDGains, [n] for a tuple."""
    single = isinstance(gains, PIDGains)
    vals = [getattr(g, field) for g in ((gains,) if single else gains)]
    if any(v is None for v in vals):
        raise ValueError(f"PIDGains.{field} is None: resolve derived limits before pid_update")
    arr = np.asarray(vals, np.float64)
    return arr.reshape(()) if single else arr


def _wrap180(x):
    # Firmware's single-step wrap (one +-360 correction), enough for differences of two
    # angles that are each in [-180, 180].
    x = jnp.where(x > 180.0, x - 360.0, x)
    return jnp.where(x < -180.0, x + 360.0, x)


def pid_update(
    gains: GainsLike,
    rate_hz: float,
    state: PIDState,
    desired,
    measured,
    wrap_error=False,
    wrap_delta=False,
) -> tuple[PIDState, jax.Array]:
    """One firmware pidUpdate per axis (kff = 0).

    gains: one PIDGains (scalar axis) or a tuple of n PIDGains (axis vector of length n, last
      dimension); static, baked into the trace.
    rate_hz: loop rate; dt = 1/rate_hz and it is also the D filter's sample rate.
    state: PIDState with fields shaped like `measured`.
    desired, measured: [..., n] (or scalar for a single PIDGains).
    wrap_error: bool or per-axis bools; wraps the error into [-180, 180] (yaw angle).
    wrap_delta: bool or per-axis bools; also wraps the measurement delta (NOT firmware).
    Returns (new_state, output) with output shaped like `measured`.
    """
    dt = 1.0 / rate_hz
    kp, ki, kd = (_per_axis(gains, f).astype(np.float32) for f in ("kp", "ki", "kd"))
    i_lim = _per_axis(gains, "i_limit").astype(np.float32)
    o_lim = _per_axis(gains, "out_limit").astype(np.float32)
    cutoff = _per_axis(gains, "d_cutoff_hz")

    desired = jnp.asarray(desired, jnp.float32)
    measured = jnp.asarray(measured, jnp.float32)

    error = desired - measured
    if np.any(wrap_error):
        error = jnp.where(np.asarray(wrap_error), _wrap180(error), error)

    # Derivative on measurement: a set-point step gives no D kick.
    delta = -(measured - state.prev_measured)
    if np.any(wrap_delta):
        delta = jnp.where(np.asarray(wrap_delta), _wrap180(delta), delta)
    deriv = delta / np.float32(dt)

    d1, d2 = state.d1, state.d2
    filt_on = cutoff > 0.0
    if np.any(filt_on):
        # Disabled axes get pass-through coefficients; their raw value is selected below.
        coeffs = [np.ones_like(cutoff), *(np.zeros_like(cutoff) for _ in range(4))]
        for i, fc in np.ndenumerate(cutoff):
            if fc > 0.0:
                for k, c in enumerate(lpf2p_coeffs(rate_hz, float(fc))):
                    coeffs[k][i] = c
        coeffs = [c.astype(np.float32) for c in coeffs]
        filtered, nd1, nd2 = lpf2p_apply(coeffs, d1, d2, deriv)
        deriv = jnp.where(filt_on, filtered, deriv)
        d1 = jnp.where(filt_on, nd1, d1)
        d2 = jnp.where(filt_on, nd2, d2)
    deriv = jnp.where(jnp.isnan(deriv), 0.0, deriv)

    integ = state.integ + error * np.float32(dt)
    integ = jnp.where(i_lim != 0.0, jnp.clip(integ, -i_lim, i_lim), integ)

    out = kp * error + kd * deriv + ki * integ
    out = jnp.where(o_lim != 0.0, jnp.clip(out, -o_lim, o_lim), out)

    new_state = PIDState(integ=integ, prev_measured=measured, d1=d1, d2=d2)
    return new_state, out
