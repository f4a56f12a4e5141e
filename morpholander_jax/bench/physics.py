"""Physics throughput of the full team step (PID + levelling + MJX) against sequential C MuJoCo.

For each world count W: W random terrains, followers hovering, one jitted `lax.scan` of `steps`
ticks of the vmapped team step. Reported: compile time, best-of-`repeats` run time, physics
steps/s (W * steps / time). The C baseline steps the same scene (one world, servos holding the
stance, rotors at hover thrust, no PID) with `mujoco.mj_step` in a loop on one thread.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from tqdm import tqdm

from morpholander_jax.system import SystemConfig, Team


@dataclasses.dataclass(frozen=True)
class BenchResult:
    worlds: int
    steps: int
    compile_s: float
    run_s: float
    steps_per_s: float


def _hover_starts(team: Team, worlds: int) -> jax.Array:
    base = jnp.stack([jnp.array([1.0, 0.4 * (1 - 2 * (i % 2)), 0.6 + 0.1 * (i // 2)])
                      for i in range(team.index.n_followers)])
    return jnp.broadcast_to(base, (worlds,) + base.shape)


def hover_worlds(team: Team, worlds: int, seed: int = 0):
    """(heights [W, nrow, ncol], models batched by terrain, their vmap axes, TeamState [W]) with the
    followers hovering over `worlds` random terrains."""
    heights = jax.vmap(team.terrain_heights)(jax.random.split(jax.random.PRNGKey(seed), worlds))
    models, axes = team.with_terrains(team.mjx_model, heights)
    init = jax.jit(jax.vmap(lambda m, h, p: team.init(m, h, p, hover=jnp.array(True)), in_axes=(axes, 0, 0)))
    return heights, models, axes, jax.block_until_ready(init(models, heights, _hover_starts(team, worlds)))


def timed(fn, *args, repeats: int) -> tuple[float, float, object]:
    """(compile s, best run s of `repeats`, output) of the jitted `fn` on `args`."""
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best, out


def bench_mjx(team: Team, worlds: int, steps: int, repeats: int = 2, seed: int = 0) -> BenchResult:
    _, models, axes, state = hover_worlds(team, worlds, seed)
    sp = jnp.zeros((steps, team.index.n_followers, 3))
    run = jax.jit(jax.vmap(lambda m, s: team.rollout(m, s, sp)[0], in_axes=(axes, 0)))
    compile_s, best, state = timed(run, models, state, repeats=repeats)
    if not bool(jnp.all(jnp.isfinite(state.data.qpos))):
        raise RuntimeError(f"non-finite state in the {worlds}-world benchmark")
    return BenchResult(worlds, steps, compile_s, best, worlds * steps / best)


def bench_c(team: Team, steps: int) -> BenchResult:
    mj = team.mj_model
    state = jax.jit(lambda m: team.init(m, jnp.zeros(team.hfield_shape), _hover_starts(team, 1)[0],
                                        hover=jnp.array(True)))(team.mjx_model)
    data = mujoco.MjData(mj)
    data.qpos[:], data.act[:] = np.asarray(state.data.qpos), np.asarray(state.data.act)
    data.ctrl[:] = np.asarray(state.data.ctrl)
    data.ctrl[team.index.follower_act] = data.act[np.asarray(team.follower_actadr)]
    mujoco.mj_forward(mj, data)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(mj, data)
    run_s = time.perf_counter() - t0
    return BenchResult(1, steps, 0.0, run_s, steps / run_s)


def run_bench(world_counts: list[int], steps: int, cfg: SystemConfig = SystemConfig(),
              out: pathlib.Path | None = None) -> dict:
    team = Team(cfg)
    device = jax.devices()[0]
    rows = [bench_mjx(team, w, steps) for w in tqdm(world_counts, desc="MJX world counts", unit="cfg")]
    c = bench_c(team, steps=max(steps, 2000))
    report = {
        "device": f"{device.platform}:{device.device_kind}",
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "n_followers": cfg.n_followers,
        "solver_iterations": cfg.solver_iterations,
        "ls_iterations": cfg.ls_iterations,
        "mjx": [dataclasses.asdict(r) for r in rows],
        "c_mujoco_sequential": dataclasses.asdict(c),
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "bench.json").write_text(json.dumps(report, indent=2))
    return report


def format_report(report: dict) -> str:
    c = report["c_mujoco_sequential"]["steps_per_s"]
    lines = [f"device {report['device']}  jax {report['jax']}  mujoco {report['mujoco']}  "
             f"followers {report['n_followers']}",
             "| worlds | steps | compile s | run s | physics steps/s | x C MuJoCo |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in report["mjx"]:
        lines.append(f"| {r['worlds']} | {r['steps']} | {r['compile_s']:.1f} | {r['run_s']:.3f} | "
                     f"{r['steps_per_s']:.3g} | {r['steps_per_s'] / c:.2f} |")
    lines.append(f"| C MuJoCo, 1 world, sequential | {report['c_mujoco_sequential']['steps']} | - | "
                 f"{report['c_mujoco_sequential']['run_s']:.3f} | {c:.3g} | 1.00 |")
    return "\n".join(lines)
