"""Recorded trials of one experiment: plain numpy arrays, saved as `trajectories_<name>.npz`."""
from __future__ import annotations

import dataclasses
import pathlib

import numpy as np


@dataclasses.dataclass(frozen=True)
class Trajectories:
    """W trials of T policy steps (step 0 is the reset state), F followers.

    pos, vel [W, T, F, 3]: follower centre (m) and velocity (m/s), world frame.
    pad [W, T, F, 3]: centre of each follower's assigned pad (top surface).
    target [W, T, F, 3]: where the task asks the follower's centre to be (hover point or landing point).
    hover [W, T]: 1 while the task asks for a hover.
    crash, blowup [W, T]: the env's crash test and physics blow-up flags at that step.
    leader_quat [W, T, 4] (wxyz), leader_tilt [W, T] (rad).
    leg_x [W, T, 4]: the levelling set-points as foot lifts (m).
    qpos [W, T, nq]: full MuJoCo positions (for video). terrain_ids [W].
    dt: policy period (s); rest_z: a resting follower's centre height above the pad (m);
    pad_half: pad half width (m); land_height (m), land_speed (m/s): the resting thresholds.
    """
    pos: np.ndarray
    vel: np.ndarray
    pad: np.ndarray
    target: np.ndarray
    hover: np.ndarray
    crash: np.ndarray
    blowup: np.ndarray
    leader_quat: np.ndarray
    leader_tilt: np.ndarray
    leg_x: np.ndarray
    qpos: np.ndarray
    terrain_ids: np.ndarray
    dt: float
    rest_z: float
    pad_half: float
    land_height: float
    land_speed: float

    @property
    def shape(self) -> tuple[int, int, int]:
        """(trials W, steps T, followers F)."""
        return self.pos.shape[:3]

    def save(self, path: pathlib.Path) -> None:
        np.savez_compressed(path, **{f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)})

    @classmethod
    def load(cls, path: pathlib.Path) -> "Trajectories":
        with np.load(path) as z:
            kw = {f.name: z[f.name] for f in dataclasses.fields(cls)}
        for name in ("dt", "rest_z", "pad_half", "land_height", "land_speed"):
            kw[name] = float(kw[name])
        return cls(**kw)
