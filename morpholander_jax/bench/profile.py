"""Where a physics tick's time goes (`bench --profile`): one change at a time, same worlds.

Rows, each a jitted `lax.scan` of `steps` ticks vmapped over W random terrains, timed as
`physics.py` does (best of `repeats`, compile apart):
- team: the full tick (firmware cascade + levelling + `mjx.step`), as `bench` times it;
- mjx.step: the bare MuJoCo step of the same scene and state, controls held;
- no contacts: mjx.step with contacts disabled (what collision + contact rows cost);
- no constraints: mjx.step with every constraint disabled (what the solver costs in all);
- solver 1/1: one Newton iteration, one line-search step (the floor of iteration tuning).
The differences between rows bound what each kind of change can buy; they are not physics a
trainer could use (the last three change results).
"""
from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from morpholander_jax.bench.physics import hover_worlds, timed
from morpholander_jax.system import Team


@dataclasses.dataclass(frozen=True)
class ProfileRow:
    name: str
    worlds: int
    steps: int
    compile_s: float
    run_s: float
    steps_per_s: float
    ncon: int  # contacts MJX allocates per world
    nefc: int  # constraint rows per world


def _variant(mj: mujoco.MjModel, name: str) -> mujoco.MjModel:
    out = copy.copy(mj)
    if name == "no contacts":
        out.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    elif name == "no constraints":
        out.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    elif name == "solver 1/1":
        out.opt.iterations, out.opt.ls_iterations = 1, 1
    return out


def profile(team: Team, worlds: int, steps: int, repeats: int = 2, seed: int = 0) -> list[ProfileRow]:
    heights, models, axes, state = hover_worlds(team, worlds, seed)
    sp = jnp.zeros((steps, team.index.n_followers, 3))
    team_run = jax.jit(jax.vmap(lambda m, s: team.rollout(m, s, sp)[0], in_axes=(axes, 0)))
    c, r, _ = timed(team_run, models, state, repeats=repeats)
    ncon, nefc = int(state.data._impl.contact.dist.shape[-1]), int(state.data._impl.efc_J.shape[-2])
    rows = [ProfileRow("team", worlds, steps, c, r, worlds * steps / r, ncon, nefc)]

    def bare(m, d):
        return jax.lax.scan(lambda x, _: (mjx.step(m, x), None), d, None, length=steps)[0]

    for name in ("mjx.step", "no contacts", "no constraints", "solver 1/1"):
        mj = _variant(team.mj_model, name)
        model = mjx.put_model(mj)
        vm, vaxes = team.with_terrains(model, heights)
        d0 = mjx.make_data(model)  # a variant has its own contact and constraint arrays
        data = jax.vmap(lambda q, v, a, u: d0.replace(qpos=q, qvel=v, act=a, ctrl=u))(
            state.data.qpos, state.data.qvel, state.data.act, state.data.ctrl)
        run = jax.jit(jax.vmap(bare, in_axes=(vaxes, 0)))
        c, r, out = timed(run, vm, data, repeats=repeats)
        if not bool(jnp.all(jnp.isfinite(out.qpos))):
            raise RuntimeError(f"non-finite state in the '{name}' profile at {worlds} worlds")
        rows.append(ProfileRow(name, worlds, steps, c, r, worlds * steps / r,
                               int(data._impl.contact.dist.shape[-1]), int(data._impl.efc_J.shape[-2])))
    return rows


def format_profile(rows: list[ProfileRow]) -> str:
    lines = ["| worlds | step | contacts | constraint rows | compile s | physics steps/s | x team |",
             "|---:|---|---:|---:|---:|---:|---:|"]
    base = {r.worlds: r.steps_per_s for r in rows if r.name == "team"}
    for r in rows:
        lines.append(f"| {r.worlds} | {r.name} | {r.ncon} | {r.nefc} | {r.compile_s:.1f} | {r.steps_per_s:.3g} | "
                     f"{r.steps_per_s / base[r.worlds]:.2f} |")
    return "\n".join(lines)
