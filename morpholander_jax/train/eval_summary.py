"""The metrics of one evaluation (brax Evaluator's names) from its per-world episode sums.

`eval/episode_<name>` and `eval/episode_<name>_std`: mean and std over the evaluation worlds of
each episode sum (`reward`, every `reward/<term>`, and the metrics the env sets on an episode's
last step, whose sum is their final value); `eval/avg_episode_length`, `eval/std_episode_length`,
`eval/epoch_eval_time`, `eval/sps`, `eval/landing_score_cm`: the end-of-episode landing error
with an episode that crashed (or blew up) counted at the world's edge (task.bounds_xy), which
ranks checkpoints (train/checkpoint.py `rank`), and `eval/landed_shift_cm`: the mean horizontal
offset from the pad's centre of the followers that landed (NaN if none), as the paper's
landing shift.
"""
from __future__ import annotations

import numpy as np

from morpholander_jax.envs.config import EnvConfig


def landing_score_cm(per_world: dict, env: EnvConfig) -> np.ndarray:
    """[W] landing error, or 100 * bounds_xy where the episode crashed or blew up."""
    failed = (np.asarray(per_world["crash"]) > 0) | (np.asarray(per_world["blowup"]) > 0)
    return np.where(failed, 100.0 * env.task.bounds_xy, np.asarray(per_world["landing_error_cm"]))


def summarize(per_world: dict, seconds: float, env: EnvConfig) -> dict:
    """per_world: name -> [W] episode sums (and 'episode_steps'), of one member."""
    steps = np.asarray(per_world["episode_steps"], np.float64)
    out = {}
    for suffix, fn in (("", np.mean), ("_std", np.std)):
        for name, value in per_world.items():
            if name != "episode_steps":
                out[f"eval/episode_{name}{suffix}"] = float(fn(np.asarray(value, np.float64)))
    worlds = len(steps)
    out.update({"eval/avg_episode_length": float(steps.mean()), "eval/std_episode_length": float(steps.std()),
                "eval/epoch_eval_time": seconds, "eval/sps": worlds * env.episode_steps / max(seconds, 1e-9),
                "eval/landing_score_cm": float(landing_score_cm(per_world, env).mean())})
    landed = float(np.sum(per_world["landed_count"]))
    out["eval/landed_shift_cm"] = float(np.sum(per_world["landed_shift_cm_total"]) / landed) if landed else float("nan")
    return out


def for_checkpoint(metrics: dict) -> dict:
    """The evaluation's summary kept in a checkpoint's meta (what `rank` and `select` read)."""
    return {"landed_fraction": metrics["eval/episode_landed_fraction"],
            "landing_score_cm": metrics["eval/landing_score_cm"],
            "landing_error_cm": metrics["eval/episode_landing_error_cm"],
            "crash": metrics["eval/episode_crash"], "reward": metrics["eval/episode_reward"]}
