"""The paper's evaluation protocol: for each experiment, `trials` held-out worlds, one policy.

`evaluate(...)` runs the trials (one jitted scan per experiment), computes the metrics, and
writes into `out`: results.json, results.md, trajectories_<experiment>.npz, the plots
(landing_positions.png, trajectories_3d.png, levelling_<experiment>.png, learning_curve.png when
the policy's run folder has metrics) and landing_<experiment>.gif (skipped, with the reason in
results.json, where no OpenGL context exists). The environment is the one the policy was trained
in (its header's env config), with the experiment's scenario and any `--set` overrides applied.
"""
from __future__ import annotations

import dataclasses
import pathlib

import jax
import numpy as np
from tqdm import tqdm

from morpholander_jax.config import from_dict, override, require, validate
from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.envs.randomization import terrain_of
from morpholander_jax.evaluate import plots, report, video
from morpholander_jax.evaluate.metrics import experiment_metrics
from morpholander_jax.evaluate.rollout import run_trials
from morpholander_jax.policy_numpy import NumpyPolicy
from morpholander_jax.system import Team

EXPERIMENTS = ("even", "uneven", "relocated")


@dataclasses.dataclass(frozen=True)
class Protocol:
    experiments: tuple[str, ...] = EXPERIMENTS
    trials: int = 16
    seed: int = 1
    rest_s: float = 1.0  # resting on the pad this long counts as a touchdown (the paper's success)
    video: bool = True
    overrides: tuple[str, ...] = ()  # dotted EnvConfig assignments, e.g. task.start_distance=2.0

    def validate(self):
        require(self.trials >= 1, "trials", f"must be >= 1, got {self.trials}")
        require(0 <= self.seed < 2 ** 20, "seed", f"must be in [0, 2^20), got {self.seed}")
        require(self.rest_s > 0, "rest_s", f"must be > 0, got {self.rest_s}")
        bad = [e for e in self.experiments if e not in EXPERIMENTS]
        require(not bad and self.experiments, "experiment", f"must be among {EXPERIMENTS}, got {bad or 'none'}")


def experiment_config(policy: NumpyPolicy, protocol: Protocol, name: str) -> EnvConfig:
    """The policy's training env with overrides, the experiment's scenario and the landing stage
    (every episode from the scenario's own start: no air starts, the paper's layout, not turned)."""
    base = from_dict(EnvConfig, policy.header["env_config"]) if "env_config" in policy.header else EnvConfig()
    base = override(base, protocol.overrides)
    cfg = dataclasses.replace(base, task=dataclasses.replace(base.task, scenario=name, stage="land",
                                                             air_start_fraction=0.0, layout_yaw_range=0.0))
    validate(cfg)
    return cfg


def check(policy: NumpyPolicy, protocol: Protocol) -> None:
    """Every config error before any work (raises ConfigError / ValueError)."""
    validate(protocol)
    for name in protocol.experiments:
        experiment_config(policy, protocol, name)


def evaluate(policy: NumpyPolicy, label: str, protocol: Protocol, out: pathlib.Path, show_progress: bool = True
             ) -> dict:
    """Run `protocol` for `policy` (`label`: where it came from, for the report) into `out`."""
    check(policy, protocol)
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {"policy": {"path": label, "source": policy.header.get("source", {})},
               "protocol": {"trials": protocol.trials, "seed": protocol.seed, "rest_s": protocol.rest_s,
                            "overrides": list(protocol.overrides), "device": jax.devices()[0].device_kind},
               "experiments": {}, "files": {}}
    trajs = {}
    bar = tqdm(protocol.experiments, desc="eval", unit="experiment", disable=not show_progress)
    for name in bar:
        bar.set_postfix_str(name)
        cfg = experiment_config(policy, protocol, name)
        seconds = cfg.task.episode_s + protocol.rest_s
        results["protocol"]["seconds"] = seconds
        tr = run_trials(cfg, policy, protocol.trials, protocol.seed, seconds)
        tr.save(out / f"trajectories_{name}.npz")
        trajs[name] = tr
        m = experiment_metrics(tr, protocol.rest_s)
        m["paper_shift_cm"] = report.PAPER_SHIFT_CM[name]
        results["experiments"][name] = m
        if protocol.video:
            team = Team(cfg.system)
            heights = None
            if name == "uneven":
                heights = np.asarray(terrain_of(team, int(tr.terrain_ids[0])))
            gif = out / f"landing_{name}.gif"
            why = video.render_gif(team.mj_model, team.index.hfield, heights, tr.qpos[0],
                                   tr.dt, gif, np.concatenate([tr.pad[0, 0], tr.pos[0, 0]]))
            results["files"][f"video_{name}"] = gif.name if why is None else f"skipped: {why}"
    results["files"]["landing_positions"] = plots.landing_positions(trajs, out, protocol.rest_s).name
    results["files"]["trajectories_3d"] = plots.trajectories_3d(trajs, out).name
    lev = "uneven" if "uneven" in trajs else next(iter(trajs))
    results["files"][f"levelling_{lev}"] = plots.levelling(trajs[lev], lev, out).name
    run = pathlib.Path(policy.header.get("source", {}).get("run", ""))
    if run.name and (run / "metrics.jsonl").is_file():
        from morpholander_jax.train.plots import learning_curve  # the run's own figure, redrawn here
        results["files"]["learning_curve"] = learning_curve(run, out / "learning_curve.png").name
    report.write(out, results)
    return results
