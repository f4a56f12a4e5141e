"""results.json and results.md of an evaluation.

results.json keys:
- `policy`: the policy file's header source (run, checkpoint, env steps) and path;
- `protocol`: trials, seed, rest_s, seconds, overrides (`--set`), terrain ids used;
- `experiments.<name>`: `experiment_metrics` output: `overall` (landing_shift_cm {mean, std, max, n}
  over landed followers, success_rate over followers, trial_success_rate, time_to_land_s,
  crashes, crash_rate (a collision of two followers is a crash), inter_drone_min_cm (the closest
  two followers came in any trial), inter_drone_trial_min_mean_cm (the mean over trials of each
  trial's closest)), `per_follower` [F] and `per_trial` lists;
  plus `paper_shift_cm`, the paper's mean landing shift for that experiment;
- `files`: plots and videos written (a video entry holds the reason where it was skipped).
"""
from __future__ import annotations

import json
import pathlib

PAPER_SHIFT_CM = {"even": 0.55, "uneven": 2.35, "relocated": 3.5}


def _f(x, digits=2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def results_table(results: dict) -> str:
    rows = ["| experiment | paper mean shift (cm) | mean shift (cm) | std (cm) | max (cm) | landed | "
            "trials all landed | crashes | time to land (s) | closest followers (cm) | mean trial's closest (cm) |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, m in results["experiments"].items():
        o = m["overall"]
        s = o["landing_shift_cm"]
        rows.append(f"| {name} | {_f(m.get('paper_shift_cm'))} | {_f(s['mean'])} | {_f(s['std'])} | {_f(s['max'])} | "
                    f"{s['n']}/{m['trials'] * m['followers']} | {o['trial_success_rate']:.0%} | {o['crashes']}/{m['trials']} | "
                    f"{_f(o['time_to_land_s']['mean'])} | {_f(o['inter_drone_min_cm'], 1)} | "
                    f"{_f(o['inter_drone_trial_min_mean_cm'], 1)} |")
    return "\n".join(rows)


def per_follower_table(results: dict) -> str:
    rows = ["| experiment | follower | mean shift (cm) | std (cm) | max (cm) | success | time to land (s) |",
            "|---|---|---|---|---|---|---|"]
    for name, m in results["experiments"].items():
        for f, p in enumerate(m["per_follower"]):
            s = p["landing_shift_cm"]
            rows.append(f"| {name} | {f} | {_f(s['mean'])} | {_f(s['std'])} | {_f(s['max'])} | {p['success_rate']:.0%} | "
                        f"{_f(p['time_to_land_s']['mean'])} |")
    return "\n".join(rows)


def write(out: pathlib.Path, results: dict) -> None:
    (out / "results.json").write_text(json.dumps(results, indent=2))
    src = results["policy"].get("source", {})
    proto = results["protocol"]
    lines = [
        "# Landing evaluation",
        "",
        f"Policy `{results['policy']['path']}` (run {src.get('run', '?')}, {src.get('env_steps', '?')} env steps). "
        f"{proto['trials']} trials per experiment, seed {proto['seed']}, held-out terrain ids (odd), "
        f"rest {proto['rest_s']} s for a touchdown, {proto['seconds']} s per trial"
        + (f", overrides: `{' '.join(proto['overrides'])}`" if proto["overrides"] else "") + ".",
        "",
        "Landing shift: horizontal distance of a follower's centre from its pad's centre at rest after touchdown,"
        " over the followers that landed. Paper: real Crazyflies, Unity-trained policy.",
        "",
        results_table(results),
        "",
        "## Per follower",
        "",
        per_follower_table(results),
        "",
        "## Files",
        "",
    ]
    for k, v in results["files"].items():
        lines.append(f"- {k}: {v}")
    (out / "results.md").write_text("\n".join(lines) + "\n")
