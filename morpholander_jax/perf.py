"""Env and training throughput against world count (`bench --env --train`), with compile time
and device memory; the physics-only benchmark is `bench.py`.

- env: the landing env as brax trains it (per-world randomization, fresh auto-reset), a jitted
  `lax.scan` of `steps` policy steps with random actions; env steps/s = W * steps / time, and
  physics steps/s = that * substeps.
- train: `ppo.train` on the shipped gpu experiment's task with num_envs = W (batch_size = W / 8, 32
  minibatches, so each training step takes 4 W samples, as gpu.py does at 4096 worlds), for
  two epochs of `train_steps` training steps each, with `StateHook` installed as `train` has it
  (without it brax compiles its epoch and its evaluation twice). Brax times each epoch; the
  second one is the sustained rate (`training/sps`). Compile time is what jax reports for
  tracing, lowering and compiling (its `/jax/core/compile/*` duration events) while the first
  epoch runs: the first epoch's time minus the second's would also count the epochs' different
  solver iterations (the Newton loop exits on convergence).
"""
from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from morpholander_jax.config import override
from morpholander_jax.envs import LandingEnv
from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.envs.wrappers import randomization_fn, wrap_for_training
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.run import ppo, ppo_kwargs
from morpholander_jax.train.state_hook import StateHook


COMPILE_EVENTS = "/jax/core/compile/"  # jaxpr trace, MLIR lowering, backend compile


def _memory() -> float | None:
    """Peak device memory in GiB where the backend reports it (GPU), else None."""
    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else peak / 2 ** 30


def bench_env(cfg: EnvConfig, worlds: int, steps: int = 100, seed: int = 0) -> dict:
    env = LandingEnv(cfg)
    rand = randomization_fn(env)
    key = jax.random.PRNGKey(seed)
    wrapped = wrap_for_training(env, episode_length=cfg.episode_steps,
                                randomization_fn=lambda sys: rand(sys, jax.random.split(key, worlds)))
    state = jax.jit(wrapped.reset)(jax.random.split(key, worlds))

    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (worlds, env.action_size), minval=-1.0, maxval=1.0)
            return wrapped.step(s, a), None
        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(state, key).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(state, key))
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(state, jax.random.PRNGKey(seed + 1)))
    run_s = time.perf_counter() - t0
    if not bool(jnp.all(jnp.isfinite(out.reward))):
        raise RuntimeError(f"non-finite reward in the {worlds}-world env benchmark")
    sps = worlds * steps / run_s
    return {"worlds": worlds, "steps": steps, "compile_s": compile_s, "run_s": run_s, "env_steps_per_s": sps,
            "physics_steps_per_s": sps * cfg.substeps, "peak_memory_gib": _memory()}


def train_config(worlds: int, train_steps: int, base: TrainConfig) -> TrainConfig:
    batch = max(1, worlds // 8)
    per_step = batch * 32 * base.ppo.unroll_length
    return override(base, [f"ppo.num_envs={worlds}", f"ppo.batch_size={batch}", "ppo.num_minibatches=32",
                           "ppo.num_evals=3", f"ppo.num_eval_envs={min(worlds, 128)}",
                           f"ppo.num_timesteps={2 * train_steps * per_step}", "curriculum.hold_fraction=0"])


def bench_train(base: TrainConfig, worlds: int, train_steps: int = 5) -> dict:
    cfg = train_config(worlds, train_steps, base)
    env = LandingEnv(cfg.env)
    p = cfg.ppo
    marks, compiles = [], []

    def progress(step, metrics):
        marks.append((time.perf_counter(), dict(metrics)))

    def on_duration(event, duration, **_):
        if event.startswith(COMPILE_EVENTS):
            compiles.append((time.perf_counter(), duration))

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    t0 = time.perf_counter()
    try:
        with StateHook().installed():
            ppo.train(env, num_timesteps=p.num_timesteps, num_evals=3, seed=cfg.seed, progress_fn=progress,
                      **ppo_kwargs(cfg, env))
    finally:
        jax.monitoring.unregister_event_duration_listener(on_duration)
    total_s = time.perf_counter() - t0
    epochs = [(t, m) for t, m in marks if "training/sps" in m]
    if len(epochs) < 2 or len(marks) < 3:
        raise RuntimeError("brax reported fewer than two training epochs")
    steps_per_epoch = p.num_timesteps // 2
    train_sps = float(epochs[1][1]["training/sps"])
    second_s = steps_per_epoch / train_sps
    # the first epoch starts after the step-0 evaluation is reported and ends before its own
    # evaluation, which brax runs before reporting the epoch
    start, end = marks[0][0], epochs[0][0]
    first_compile = sum(d for t, d in compiles if start <= t <= end)
    return {"worlds": worlds, "env_steps": p.num_timesteps, "train_sps": train_sps,
            "compile_s": first_compile, "epoch_s": second_s, "total_s": total_s, "peak_memory_gib": _memory(),
            "batch_size": p.batch_size, "num_minibatches": p.num_minibatches}


def run_perf(world_counts: list[int], base: TrainConfig, env_steps: int, train_steps: int, do_env: bool,
             do_train: bool) -> dict:
    report = {"env": [], "train": []}
    for w in world_counts:
        if do_env:
            report["env"].append(bench_env(base.env, w, env_steps))
        if do_train:
            report["train"].append(bench_train(base, w, train_steps))
    return report


def format_perf(report: dict) -> str:
    lines = []
    if report["env"]:
        lines += ["| worlds | compile s | env steps/s | physics steps/s | peak GiB |", "|---:|---:|---:|---:|---:|"]
        for r in report["env"]:
            mem = "-" if r["peak_memory_gib"] is None else f"{r['peak_memory_gib']:.1f}"
            lines.append(f"| {r['worlds']} | {r['compile_s']:.1f} | {r['env_steps_per_s']:.3g} | "
                         f"{r['physics_steps_per_s']:.3g} | {mem} |")
    if report["train"]:
        lines += ["", "| worlds | training compile s | sustained env steps/s (PPO) | epoch s | peak GiB |",
                  "|---:|---:|---:|---:|---:|"]
        for r in report["train"]:
            mem = "-" if r["peak_memory_gib"] is None else f"{r['peak_memory_gib']:.1f}"
            lines.append(f"| {r['worlds']} | {r['compile_s']:.1f} | {r['train_sps']:.3g} | {r['epoch_s']:.2f} | {mem} |")
    return "\n".join(lines)
