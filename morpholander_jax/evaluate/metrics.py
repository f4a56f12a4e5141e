"""The paper's landing metrics from recorded trials (numpy).

A follower is resting at a step by the env's landing rule (`envs.episode_end.resting`: within the
pad's half width of its assigned pad's centre horizontally, within land_height of the resting
height, slower than land_speed, no hover asked). Its touchdown is the first step of the first run of resting
steps lasting `rest_s`; the trial counts only steps before its first crash or blow-up.
- landing shift: horizontal distance (cm) from the follower's centre to its pad's centre at the
  end of that rest window (the paper's "landing shift");
- success: the follower has such a touchdown; time to land: touchdown time from the trial start;
- crash: the trial crashed (a collision of two followers included) or blew up before every
  follower had touched down;
- inter-drone distance: per trial the minimum distance between follower centres (cm); over the
  trials, their minimum (`inter_drone_min_cm`) and the mean of the per-trial minima
  (`inter_drone_trial_min_mean_cm`).
"""
from __future__ import annotations

import math

import numpy as np

from morpholander_jax.envs.episode_end import resting as landing_rule
from morpholander_jax.evaluate.trajectories import Trajectories


def live_mask(tr: Trajectories) -> np.ndarray:
    """[W, T] bool: steps before the trial's first crash or blow-up."""
    bad = tr.crash | tr.blowup
    return np.cumsum(bad, axis=1) == 0


def resting(tr: Trajectories) -> np.ndarray:
    """[W, T, F] bool: the env's landing rule (envs/episode_end.py) at each live step."""
    horiz = np.linalg.norm(tr.pos[..., :2] - tr.pad[..., :2], axis=-1)
    dz = tr.pos[..., 2] - (tr.pad[..., 2] + tr.rest_z)
    speed = np.linalg.norm(tr.vel, axis=-1)
    ok = landing_rule(horiz, dz, speed, tr.hover[..., None], tr.pad_half, tr.land_height, tr.land_speed)
    return ok & live_mask(tr)[..., None]


def rest_steps(tr: Trajectories, rest_s: float) -> int:
    """Policy steps in a rest window of rest_s seconds."""
    return max(1, math.ceil(rest_s / tr.dt - 1e-9))


def touchdowns(tr: Trajectories, rest_s: float = 1.0) -> np.ndarray:
    """[W, F] int: index of the touchdown step, -1 where the follower never rested rest_s."""
    rest = resting(tr)
    n = rest_steps(tr, rest_s)
    W, T, F = rest.shape
    # run[t] = number of consecutive resting steps ending at t
    run = np.zeros((W, T, F), np.int32)
    acc = np.zeros((W, F), np.int32)
    for t in range(T):
        acc = np.where(rest[:, t], acc + 1, 0)
        run[:, t] = acc
    done = run >= n
    first_end = np.where(done.any(axis=1), done.argmax(axis=1), -1)
    return np.where(first_end >= 0, first_end - n + 1, -1)


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, np.float64)
    if x.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std()), "min": float(x.min()), "max": float(x.max()),
            "n": int(x.size)}


def _listed(x: np.ndarray) -> list:
    """A JSON-able nested list with NaN and inf as None."""
    x = np.asarray(x, np.float64)
    if x.ndim:
        return [_listed(v) for v in x]
    return float(x) if np.isfinite(x) else None


def experiment_metrics(tr: Trajectories, rest_s: float = 1.0) -> dict:
    """Metrics for one experiment: `overall` and one entry per follower, plus per-trial arrays."""
    W, T, F = tr.shape
    td = touchdowns(tr, rest_s)
    n = rest_steps(tr, rest_s)
    ok = td >= 0
    end = np.clip(td + n - 1, 0, T - 1)
    w_idx, f_idx = np.meshgrid(np.arange(W), np.arange(F), indexing="ij")
    at_rest = tr.pos[w_idx, end, f_idx, :2] - tr.pad[w_idx, end, f_idx, :2]  # [W, F, 2]
    shift_cm = 100.0 * np.linalg.norm(at_rest, axis=-1)
    time_s = td * tr.dt
    crashed = ~live_mask(tr)  # [W, T]
    crash_time = np.where(crashed.any(axis=1), crashed.argmax(axis=1), T)  # first bad step
    crash_before_landing = crash_time < np.where(ok.all(axis=1), end.max(axis=1), T)
    if F > 1:
        d = np.linalg.norm(tr.pos[:, :, :, None] - tr.pos[:, :, None, :], axis=-1)  # [W, T, F, F]
        d = np.where(np.eye(F, dtype=bool), np.inf, d)
        d = np.where(~crashed[..., None, None], d, np.inf)
        min_dist_cm = 100.0 * d.min(axis=(1, 2, 3))
    else:
        min_dist_cm = np.full(W, np.nan)

    finite_min = min_dist_cm[np.isfinite(min_dist_cm)]
    per_follower = []
    for f in range(F):
        sel = ok[:, f]
        per_follower.append({"landing_shift_cm": _stats(shift_cm[sel, f]), "success_rate": float(sel.mean()),
                             "time_to_land_s": _stats(time_s[sel, f])})
    overall = {"landing_shift_cm": _stats(shift_cm[ok]), "success_rate": float(ok.mean()),
               "time_to_land_s": _stats(time_s[ok]), "trial_success_rate": float(ok.all(axis=1).mean()),
               "crashes": int(crash_before_landing.sum()), "crash_rate": float(crash_before_landing.mean()),
               "inter_drone_min_cm": _stats(finite_min)["min"],
               "inter_drone_trial_min_mean_cm": _stats(finite_min)["mean"]}
    return {"trials": W, "followers": F, "rest_s": rest_s, "overall": overall, "per_follower": per_follower,
            "per_trial": {"touchdown_s": _listed(np.where(ok, time_s, np.nan)),
                          "landing_shift_cm": _listed(np.where(ok, shift_cm, np.nan)),
                          "crashed": crash_before_landing.tolist(), "inter_drone_min_cm": _listed(min_dist_cm),
                          "terrain_id": np.asarray(tr.terrain_ids).tolist()}}
