"""Evaluation figures (matplotlib, Agg): landing positions per pad, 3D trajectories, levelling."""
from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from morpholander_jax.evaluate.metrics import rest_steps, touchdowns  # noqa: E402
from morpholander_jax.evaluate.trajectories import Trajectories  # noqa: E402


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _yaw(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def axis_limit(points: list[np.ndarray], minimum: float = 3.0, margin: float = 1.15) -> float:
    """Half width of a square view centred on 0 that shows every point ([n, 2] arrays)."""
    extent = max((float(np.abs(p).max()) for p in points if p.size), default=0.0)
    return max(minimum, margin * extent)


def landing_positions(trajs: dict[str, Trajectories], out: pathlib.Path, rest_s: float = 1.0) -> pathlib.Path:
    """The paper's panel a: each follower's resting position relative to its pad's centre, in the
    leader's heading frame (cm), one panel per experiment, the pad square drawn."""
    fig, axes = plt.subplots(1, len(trajs), figsize=(4.2 * len(trajs), 4.2), squeeze=False)
    for ax, (name, tr) in zip(axes[0], trajs.items()):
        td = touchdowns(tr, rest_s)
        W, T, F = tr.shape
        n = rest_steps(tr, rest_s)
        half = 100 * tr.pad_half
        ax.add_patch(plt.Rectangle((-half, -half), 2 * half, 2 * half, fill=False, color="0.4"))
        shown = []
        for f in range(F):
            ok = td[:, f] >= 0
            if not ok.any():
                continue
            w = np.nonzero(ok)[0]
            t = np.minimum(td[w, f] + n - 1, T - 1)
            d = tr.pos[w, t, f, :2] - tr.pad[w, t, f, :2]
            yaw = _yaw(tr.leader_quat[w, t])
            c, s = np.cos(-yaw), np.sin(-yaw)
            local = 100 * np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], -1)
            ax.scatter(local[:, 0], local[:, 1], s=18, label=f"follower {f}")
            shown.append(local)
        ax.plot(0, 0, "k+", ms=12)
        lim = axis_limit(shown, minimum=1.1 * half)  # the pad square always in view
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal", title=f"{name}: landing positions",
               xlabel="x along leader heading (cm)", ylabel="y (cm)")
        if shown:
            ax.legend(fontsize=8)
        else:
            ax.text(0, lim / 2, "no follower landed", ha="center")
    return _save(fig, out / "landing_positions.png")


def trajectories_3d(trajs: dict[str, Trajectories], out: pathlib.Path, trial: int = 0) -> pathlib.Path:
    """The paper's panel b: both followers' 3D paths of one trial per experiment, pads drawn."""
    fig = plt.figure(figsize=(5 * len(trajs), 4.5))
    for k, (name, tr) in enumerate(trajs.items()):
        ax = fig.add_subplot(1, len(trajs), k + 1, projection="3d")
        W, T, F = tr.shape
        for f in range(F):
            p = tr.pos[trial, :, f]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], label=f"follower {f}")
            ax.scatter(*p[0], marker="o", s=15)
            pad = tr.pad[trial, -1, f]
            h = tr.pad_half
            sq = np.array([[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]])
            ax.plot(pad[0] + sq[:, 0], pad[1] + sq[:, 1], np.full(5, pad[2]), color="k", lw=1)
        ax.set(title=f"{name}: trial {trial}", xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        ax.legend(fontsize=8)
    return _save(fig, out / "trajectories_3d.png")


def levelling_trial(leader_tilt: np.ndarray) -> int:
    """The trial whose leader tilts most ([trials, T] rad): the leader starts level, so on gentle
    terrain a trial may show no levelling at all, and the figure should show the algorithm work."""
    return int(np.argmax(np.max(leader_tilt, axis=1)))


def levelling(tr: Trajectories, name: str, out: pathlib.Path, trial: int | None = None) -> pathlib.Path:
    """The leader's base tilt and its four feet's lift set-points over time (the paper's levelling figure),
    for `trial`, by default the one with the largest tilt."""
    label = f"trial {trial}"
    if trial is None:
        trial = levelling_trial(tr.leader_tilt)
        label = f"trial {trial} (the most tilted)"
    t = np.arange(tr.shape[1]) * tr.dt
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    a1.plot(t, np.degrees(tr.leader_tilt[trial]))
    a1.set(ylabel="base tilt (deg)", title=f"{name}: leader levelling, {label}")
    for leg in range(tr.leg_x.shape[-1]):
        a2.plot(t, 1000 * tr.leg_x[trial, :, leg], label=f"leg {leg}")
    a2.set(xlabel="time (s)", ylabel="foot lift set-point (mm)")
    a2.legend(fontsize=8, ncol=4)
    return _save(fig, out / f"levelling_{name}.png")
