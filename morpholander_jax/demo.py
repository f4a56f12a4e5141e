"""A scripted landing on the simulation core, without a trained policy.

The leader stands on a random uneven terrain and levels itself (Algorithm 1); each follower
starts on the ground 1.5 m away, 75 cm from the other, and flies to the opposite pad with a
hand-written guidance law that outputs velocity set-points to the firmware PID cascade: climb
to the approach height, move above the pad, descend. Writes a trajectory (.npz) and a plot.

The default terrain (DEMO_SEED) has a bump under leg 3's foot, 2.2 cm above the ground under
the other three: the leader stands tilted 4 deg and Algorithm 1 lifts that foot 2 cm (x = 20)
until the base is level (0.05 deg by t = 3 s). Where the ground under the four feet is nearly
even, the tilt stays below the levelling's tilt gate and the set-points stay 0.
"""
from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from morpholander_jax.system import SystemConfig, Team, quat_tilt

DEMO_SEED = 1  # terrain key of the default terrain (see above)
APPROACH = 0.35  # m above the pad
GAIN = 1.5  # 1/s, position error -> velocity set-point
V_MAX = 0.5  # m/s


def guidance(pos: jax.Array, pad: jax.Array) -> jax.Array:
    """Velocity set-points [F, 3] steering followers at pos [F, 3] onto their pads [F, 3]."""
    horiz = jnp.linalg.norm(pad[:, :2] - pos[:, :2], axis=-1, keepdims=True)
    climb = jnp.where(horiz > 0.03, pad[:, 2:] + APPROACH, pad[:, 2:] + 0.005)
    target = jnp.concatenate([pad[:, :2], climb], axis=-1)
    # Go up first, then across: no horizontal motion while far below the approach height.
    low = (pos[:, 2:] < pad[:, 2:] + 0.6 * APPROACH) & (horiz > 0.03)
    err = target - pos
    err = jnp.where(low, err * jnp.array([0.0, 0.0, 1.0]), err)
    return jnp.clip(GAIN * err, -V_MAX, V_MAX)


def run_demo(out: pathlib.Path, seconds: float = 10.0, seed: int = DEMO_SEED, cfg: SystemConfig = SystemConfig()
             ) -> dict:
    team = Team(cfg)
    heights = team.terrain_heights(jax.random.PRNGKey(seed))
    model = team.with_terrain(team.mjx_model, heights)
    F = team.index.n_followers
    starts = jnp.array([[1.5, 0.375 * (1 - 2 * (i % 2)) * (1 + i // 2), 0.0] for i in range(F)])
    pad_of = np.array([(i + 1) % 2 for i in range(F)])  # right drone -> left pad and vice versa
    state = jax.jit(lambda m: team.init(m, heights, starts))(model)

    def tick(st, _):
        pads = team.pad_pos(st.data)[pad_of]
        sp = guidance(team.sensors(st.data).pos, pads)
        st = team.step(model, st, sp)
        return st, (team.sensors(st.data).pos, pads, quat_tilt(team.leader_quat(st.data)), st.level.x)

    ticks = max(1, round(seconds * cfg.physics_hz))
    chunk = min(500, ticks)  # one compiled scan; the last chunk's surplus ticks are dropped
    run = jax.jit(lambda st: jax.lax.scan(tick, st, None, length=chunk))
    recs = []
    for _ in range(-(-ticks // chunk)):
        state, rec = run(state)
        recs.append(jax.device_get(rec))
    pos, pads, tilt, x = (np.concatenate([r[i] for r in recs])[:ticks] for i in range(4))
    t = np.arange(pos.shape[0]) / cfg.physics_hz
    shift = np.linalg.norm(pos[-1, :, :2] - pads[-1, :, :2], axis=-1)
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "trajectory.npz", t=t, follower_pos=pos, pad_pos=pads, leader_tilt=tilt, leg_setpoint=x,
             heights=np.asarray(heights))
    _plot(out / "demo.png", t, pos, pads, np.degrees(tilt), x, cfg)
    return {"landing_shift_cm": (100 * shift).tolist(), "final_tilt_deg": float(np.degrees(tilt[-1])),
            "max_tilt_deg": float(np.degrees(tilt).max()), "final_leg_setpoints": x[-1].tolist(),
            "files": ["trajectory.npz", "demo.png"]}


def _plot(path, t, pos, pads, tilt_deg, x, cfg: SystemConfig):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lev = cfg.levelling
    fig = plt.figure(figsize=(15, 4.8))
    # The 3D panel's tick labels and z label reach past its axes box, which tight_layout does not
    # see: fixed margins and spacing keep them clear of the next panel's labels.
    grid = fig.add_gridspec(1, 3, width_ratios=(1.15, 1, 1), left=0.01, right=0.94, bottom=0.12, top=0.9,
                            wspace=0.32)
    ax = fig.add_subplot(grid[0], projection="3d")
    for f in range(pos.shape[1]):
        line, = ax.plot(pos[:, f, 0], pos[:, f, 1], pos[:, f, 2], label=f"cf{f}")
        ax.scatter(*pads[-1, f], marker="o", s=60, color=line.get_color())
    ax.set(xlabel="x [m]", ylabel="y [m]", title="follower trajectories (dots: pads)")
    ax.set_zlabel("z [m]", labelpad=6)
    ax.legend(loc="upper left")
    ax2 = fig.add_subplot(grid[1])
    ax2.plot(t, tilt_deg, label="leader tilt")
    if lev.tilt_gate > 0:
        ax2.axhline(lev.tilt_gate, color="0.5", linestyle="--", label=f"tilt gate {lev.tilt_gate:g} deg")
    ax2.axvline(lev.start_time, color="0.7", linestyle=":", label="levelling starts")
    ax2.set(xlabel="t [s]", ylabel="leader tilt [deg]", title="leader levelling")
    ax2.legend()
    ax3 = fig.add_subplot(grid[2])
    ax3.plot(t, x)
    top = max(float(x.max()), 2 * lev.raise_step)
    ax3.set(xlabel="t [s]", ylabel="leg set-point x", ylim=(-0.05 * top, 1.1 * top), title="Algorithm 1 set-points")
    lift_cm = 100 * lev.max_lift / lev.x_max  # foot lift per unit of x
    ax3.secondary_yaxis("right", functions=(lambda v: v * lift_cm, lambda v: v / lift_cm)).set_ylabel("foot lift [cm]")
    ax3.legend([f"leg{k}" for k in range(x.shape[1])])
    fig.savefig(path, dpi=110)
    plt.close(fig)
