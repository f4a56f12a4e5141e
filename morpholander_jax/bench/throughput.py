"""Env and training throughput against world count (`bench --env --train`), with compile time
and device memory; the physics-only benchmark is `physics.py`.

- env: the landing env as brax trains it (per-world randomization, fresh auto-reset), a jitted
  `lax.scan` of `steps` policy steps with random actions; env steps/s = W * steps / time, and
  physics steps/s = that * substeps.
- train: the trainer of `train` (train/ppo.py, K = 1) on the shipped gpu experiment's task with
  num_envs = W (batch_size = W / 8, 32 minibatches, so each training step takes 4 W samples, as
  gpu.py does at 4096 worlds), for two evaluation intervals of `train_steps` training steps each
  and no evaluation. Compile time is the ahead-of-time compile of the training epoch; the second
  interval's env steps over its time are the sustained rate (`training/sps`): the first interval
  would also count the epochs' different solver iterations (the Newton loop exits on convergence).
"""
from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from morpholander_jax.config import override
from morpholander_jax.envs import LandingEnv
from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.envs.randomization import randomization_fn
from morpholander_jax.envs.wrappers import wrap_for_training
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.loop import Position, drive
from morpholander_jax.train.plan import eval_steps
from morpholander_jax.train.ppo import Trainer, hyper_of


def _memory() -> float | None:
    """Peak device memory in GiB where the backend reports it (GPU), else None."""
    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else peak / 2 ** 30


def bench_env(cfg: EnvConfig, worlds: int, steps: int = 100, seed: int = 0, unroll_length: int = 10) -> dict:
    """The wrapped env's steps/s under random actions, its pool of fresh starts refreshed every
    `unroll_length` steps as the trainer does (`steps` rounded up to whole unrolls)."""
    env = LandingEnv(cfg)
    rand = randomization_fn(env)
    key = jax.random.PRNGKey(seed)
    wrapped = wrap_for_training(env, episode_length=cfg.episode_steps,
                                randomization_fn=lambda sys: rand(sys, jax.random.split(key, worlds)))
    state = jax.jit(wrapped.reset)(jax.random.split(key, worlds))

    unrolls = -(-steps // unroll_length)
    steps = unrolls * unroll_length

    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (worlds, env.action_size), minval=-1.0, maxval=1.0)
            return wrapped.step(s, a), None

        def unroll(s, k):
            return jax.lax.scan(body, wrapped.refresh(s), jax.random.split(k, unroll_length))[0], None
        return jax.lax.scan(unroll, state, jax.random.split(key, unrolls))[0]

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
    t0 = time.perf_counter()
    trainer = Trainer(cfg)
    hyper = trainer.put_hyper(hyper_of([cfg]))
    carry = trainer.start(0, trainer.init(hyper), hyper)
    trainer.prepare(0, carry, hyper, evaluate=False)
    compile_s = sum(s for (name, _, _), s in trainer.compile_s.items() if name == "epoch")
    timed = []  # (metrics, training seconds) of the plan's two intervals
    drive(trainer, hyper, carry, 0, eval_steps(cfg, trainer.stages), Position(),
          lambda stage, index, carry, metrics, seconds: timed.append((metrics, seconds)), evaluate=False)
    (_, first_s), (metrics, second_s) = timed
    if not np.all(np.isfinite(metrics["training/total_loss"])):
        raise RuntimeError(f"non-finite loss in the {worlds}-world training benchmark")
    steps = trainer.stages[0].steps_per_eval * cfg.ppo.env_steps_per_training_step
    return {"worlds": worlds, "env_steps": 2 * steps, "train_sps": steps / second_s, "compile_s": compile_s,
            "epoch_s": second_s, "first_epoch_s": first_s, "total_s": time.perf_counter() - t0,
            "peak_memory_gib": _memory(), "batch_size": cfg.ppo.batch_size,
            "num_minibatches": cfg.ppo.num_minibatches}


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
