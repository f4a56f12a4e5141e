"""Curriculum training with brax PPO, checkpoints at every evaluation and exact-state resume.

The run is planned in epochs (brax: one epoch = the training steps between two evaluations).
Each curriculum stage is one `ppo.train` call; `StateHook` hands the full TrainingState from
one stage to the next and from a checkpoint into a resumed run, so policy, value, normaliser,
optimizer state and step count all continue. Every call uses the run's seed, so each world keeps
its randomized terrain, masses and lags for the whole run, stages and resumes included (brax
draws them from the seed), and a resumed stage keeps its epoch size. brax keeps its epoch keys
local, so a resumed or later stage restarts that key sequence: resuming is deterministic but
does not replay the uninterrupted run's random numbers.

Run folder: config.json (resolved), metrics.jsonl, tensorboard/, checkpoints/<env steps>/,
learning_curve.png, and final.json once finished.
"""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import time

import jax
import numpy as np

from morpholander_jax.config import to_json
from morpholander_jax.envs import LandingEnv
from morpholander_jax.envs.wrappers import randomization_fn, wrap_for_training
from morpholander_jax.train import compat
from morpholander_jax.train.checkpoint import Checkpoints
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.logger import RunLogger
from morpholander_jax.train.networks import make_team_networks
from morpholander_jax.train.plots import learning_curve
from morpholander_jax.train.state_hook import StateHook, env_steps

compat.install()
from brax.training.agents.ppo import train as ppo  # noqa: E402  (after the jax compatibility shim)


@dataclasses.dataclass(frozen=True)
class Stage:
    name: str  # "hold" or "land"
    epochs: int
    steps_per_epoch: int  # brax training steps per epoch

    def env_steps(self, cfg: TrainConfig) -> int:
        return self.epochs * self.steps_per_epoch * cfg.ppo.env_steps_per_training_step


def plan(cfg: TrainConfig) -> list[Stage]:
    """Split num_timesteps and num_evals - 1 epochs over the curriculum stages."""
    p = cfg.ppo
    epochs = p.num_evals - 1
    fractions = [("hold", cfg.curriculum.hold_fraction), ("land", 1.0 - cfg.curriculum.hold_fraction)]
    fractions = [(n, f) for n, f in fractions if f > 0]
    if len(fractions) > epochs:
        raise ValueError(f"ppo.num_evals = {p.num_evals} leaves fewer epochs than curriculum stages")
    counts = [max(1, round(epochs * f)) for _, f in fractions]
    counts[-1] = epochs - sum(counts[:-1])
    stages = []
    for (name, f), n in zip(fractions, counts):
        per = math.ceil(p.num_timesteps * f / (n * p.env_steps_per_training_step))
        stages.append(Stage(name, n, max(1, per)))
    return stages


def stage_env(cfg: TrainConfig, stage: Stage) -> LandingEnv:
    return LandingEnv(dataclasses.replace(cfg.env, task=dataclasses.replace(cfg.env.task, stage=stage.name)))


def init_distributed(cfg: TrainConfig) -> None:
    """Join the multi-host run (distributed.enabled); must come before any other jax call."""
    d = cfg.distributed
    if d.enabled and not jax.distributed.is_initialized():
        jax.distributed.initialize(coordinator_address=d.coordinator_address, num_processes=d.num_processes,
                                   process_id=d.process_id)


def check_devices(cfg: TrainConfig) -> int:
    """Local devices brax will use. Worlds and batches must split evenly over all devices in use:
    each device steps num_envs / D worlds and takes batch_size / D samples of every minibatch."""
    n = jax.local_device_count()
    if cfg.ppo.max_devices_per_host:
        n = min(n, cfg.ppo.max_devices_per_host)
    total = n * jax.process_count()
    for key in ("num_envs", "batch_size"):
        value = getattr(cfg.ppo, key)
        if value % total:
            raise ValueError(f"ppo.{key} = {value} must be a multiple of the {total} devices in use "
                             f"({n} per host x {jax.process_count()} hosts)")
    return n


def process_folder(out: pathlib.Path) -> pathlib.Path:
    """Process 0 of a multi-host run writes the run folder; process i > 0 its own `process_i/`."""
    i = jax.process_index()
    return out if i == 0 else out / f"process_{i}"


def ppo_kwargs(cfg: TrainConfig, env: LandingEnv) -> dict:
    p = cfg.ppo
    return dict(
        num_envs=p.num_envs, num_eval_envs=p.num_eval_envs, episode_length=cfg.env.episode_steps,
        unroll_length=p.unroll_length, batch_size=p.batch_size, num_minibatches=p.num_minibatches,
        num_updates_per_batch=p.num_updates_per_batch, learning_rate=p.learning_rate, entropy_cost=p.entropy_cost,
        discounting=p.discounting, gae_lambda=p.gae_lambda, clipping_epsilon=p.clipping_epsilon,
        reward_scaling=p.reward_scaling, max_grad_norm=p.max_grad_norm,
        normalize_observations=p.normalize_observations, deterministic_eval=p.deterministic_eval,
        # brax's default (the Python float 0.0) is weak-typed until the first epoch strips it, so
        # the step-0 evaluation compiled its rollout once more than the later ones
        normalize_observations_std_eps=np.float32(0.0),
        max_devices_per_host=p.max_devices_per_host or None,
        network_factory=make_team_networks(env.n_followers, p.policy_hidden, p.value_hidden, noise_scale=p.noise_scale),
        randomization_fn=randomization_fn(env), wrap_env_fn=wrap_for_training,
    )


def train(cfg: TrainConfig, out: pathlib.Path, resume: bool = False, show_progress: bool = True) -> dict:
    """Train (or continue) the run in `out`; returns the final summary (also final.json)."""
    init_distributed(cfg)
    out = process_folder(pathlib.Path(out))
    stages = plan(cfg)
    check_devices(cfg)
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        (out / "config.json").write_text(to_json(cfg))
    ckpts = Checkpoints(out / "checkpoints", cfg.keep_checkpoints)
    hook = StateHook()
    position = {"stage": 0, "stage_epoch": 0}
    if resume and ckpts.latest_step() is not None:
        step0 = ckpts.latest_step()
        position = {k: ckpts.meta(step0)[k] for k in ("stage", "stage_epoch")}
        hook.restore = lambda template: ckpts.restore(step0, template)
    else:
        step0 = 0
    total = sum(s.env_steps(cfg) for s in stages)
    logger = RunLogger(out, total, step0, show=show_progress)
    t0 = time.time()
    last = {}
    try:
        for si, stage in enumerate(stages):
            done = position["stage_epoch"] if si == position["stage"] else (stage.epochs if si < position["stage"] else 0)
            remaining = stage.epochs - done
            if remaining <= 0:
                continue
            env = stage_env(cfg, stage)
            counter = {"epoch": done}

            def save_checkpoint(step, make_policy, params, _si=si, _counter=counter):
                state = hook.latest_host()
                if state is None:
                    return  # the run's first call: nothing trained yet
                steps = env_steps(state)
                if ckpts.latest_step() == steps:
                    return  # a stage's or a resume's first call: that state is saved already
                _counter["epoch"] += 1
                ckpts.save(steps, state, {"stage": _si, "stage_epoch": _counter["epoch"], "stage_name": stages[_si].name})

            def progress(step, metrics, _name=stage.name):
                nonlocal last
                if hook.restore is not None:
                    return  # brax's step-0 evaluation of its fresh parameters, not of the state to restore
                if hook.latest is not None:  # brax reports 0 at a stage's start; the state knows the run's step
                    step = env_steps(hook.latest_host())
                last = logger.log(step, metrics, stage=_name)

            with hook.installed():
                ppo.train(env, num_timesteps=remaining * stage.steps_per_epoch * cfg.ppo.env_steps_per_training_step,
                          num_evals=remaining + 1, seed=cfg.seed, progress_fn=progress,
                          policy_params_fn=save_checkpoint, **ppo_kwargs(cfg, env))
            if hook.calls == 0:
                raise RuntimeError("brax did not pass its TrainingState through the hook; see train/state_hook.py")
            latest = hook.latest_host()
            hook.restore = lambda template, _s=latest: _s  # hand the state to the next stage
    finally:
        logger.close()
        ckpts.close()
    summary = {"env_steps": logger.step, "wall_s": round(time.time() - t0, 1), "device": jax.devices()[0].device_kind,
               "final_metrics": {k: v for k, v in last.items() if k.startswith("eval/") or k == "training/sps"}}
    (out / "final.json").write_text(json.dumps(summary, indent=2))
    if (out / "metrics.jsonl").exists():
        learning_curve(out)
    return summary
