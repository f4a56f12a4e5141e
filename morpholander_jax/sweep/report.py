"""The sweep's tables and plots: sweep.csv, sweep.md, sweep.png, curves.png.

One row per member: its swept values and seed, per evaluated experiment the mean landing shift
(cm, the paper's evaluation protocol; empty where no follower landed), success rate (the share of
followers landed), crashes and crash rate, the last training epoch's landing error and return,
env steps, and the wall-clock of its batched group. curves.png: every member's learning curves
(its metrics.jsonl rows against env steps), one line each.
"""
from __future__ import annotations

import csv
import io
import json
import math
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def row(member: str, values: dict, results: dict, last: dict, steps: int, group_wall_s: float, group_size: int,
        eval_wall_s: float) -> dict:
    out = {"member": member, **values}
    for name, m in results["experiments"].items():
        o = m["overall"]
        out[f"{name}_shift_cm"] = o["landing_shift_cm"]["mean"]
        out[f"{name}_success"] = o["success_rate"]
        out[f"{name}_crashes"] = o["crashes"]
        out[f"{name}_crash_rate"] = o["crash_rate"]
    out.update(train_error_cm=last.get("episode/landing_error_cm"), train_return=last.get("episode/sum_reward"),
               env_steps=steps, group_size=group_size, group_wall_s=group_wall_s, eval_wall_s=eval_wall_s)
    return out


def _cell(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _columns(rows: list[dict]) -> list[str]:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    return cols


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_columns(rows), lineterminator="\n")
    w.writeheader()
    w.writerows([{k: ("" if v is None else v) for k, v in r.items()} for r in rows])
    return buf.getvalue()


def markdown(rows: list[dict], group_log: list[dict]) -> str:
    cols = _columns(rows)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(r.get(c)) for c in cols) + " |" for r in rows]
    lines += ["", "| group | members | device | worlds/member | batched s | sequential s | speed-up |",
              "|---|---|---|---|---|---|---|"]
    for i, g in enumerate(group_log):
        lines.append(f"| {i} | {', '.join(g['members'])} | {g['device']} | {g['worlds_per_member']} | "
                     f"{_cell(g['batched_wall_s'])} | {_cell(g.get('sequential_wall_s'))} | {_cell(g.get('speedup'))} |")
    return "\n".join(lines) + "\n"


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def plot(rows: list[dict], keys: list[str], experiments, out: pathlib.Path) -> pathlib.Path:
    """Landing error against each swept key: evaluated shift per experiment (o) and the final
    training error (x), one point per member."""
    keys = [k for k in keys if k != "seed"] or ["seed"]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.4), squeeze=False)
    for ax, key in zip(axes[0], keys):
        labels = sorted({str(r[key]) for r in rows}, key=lambda t: (_number(t) is None, _number(t) or 0, t))
        numeric = all(_number(t) is not None for t in labels)
        x_of = (lambda t: _number(t)) if numeric else (lambda t: labels.index(t))
        for name in experiments:
            pts = [(x_of(str(r[key])), r[f"{name}_shift_cm"]) for r in rows if r.get(f"{name}_shift_cm") is not None]
            if pts:
                ax.scatter(*zip(*pts), marker="o", label=f"{name} (eval)")
        pts = [(x_of(str(r[key])), r["train_error_cm"]) for r in rows if r.get("train_error_cm") is not None]
        if pts:
            ax.scatter(*zip(*pts), marker="x", color="grey", label="training")
        if numeric and len(labels) > 2 and min(_number(t) for t in labels) > 0 and \
                max(_number(t) for t in labels) / min(_number(t) for t in labels) > 20:
            ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(key)
        ax.set_ylabel("landing error [cm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "sweep.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


CURVES = (("episode/sum_reward", "training episode return"), ("episode/landing_error_cm", "training landing error [cm]"),
          ("episode/success", "training success rate"), ("episode/crash", "training crash rate"))


def curves(metrics: dict[str, pathlib.Path], labels: dict[str, str], out: pathlib.Path) -> pathlib.Path | None:
    """curves.png: the CURVES of every member (id -> its metrics.jsonl) against env steps, one
    line per member labelled by its swept values, intervals without an ended episode left out;
    None without any rows."""
    runs = {m: [json.loads(t) for t in p.read_text().splitlines() if t.strip()]
            for m, p in metrics.items() if p.is_file()}
    runs = {m: r for m, r in runs.items() if r}
    if not runs:
        return None
    fig, axes = plt.subplots(1, len(CURVES), figsize=(4.2 * len(CURVES), 3.4), squeeze=False)
    for ax, (key, title) in zip(axes[0], CURVES):
        for m, rs in runs.items():
            # an interval in which no episode ended has no episode metrics (its means read 0)
            pts = [(r["step"], r[key]) for r in rs if r.get(key) is not None and r.get("episodes", 1) > 0]
            if pts:
                ax.plot(*zip(*pts), marker=".", label=f"{m} {labels.get(m, '')}".strip())
        ax.set_xlabel("env steps")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    path = out / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write(out: pathlib.Path, rows: list[dict], keys: list[str], experiments, group_log: list[dict],
          sweep: dict, metrics: dict[str, pathlib.Path] | None = None) -> None:
    """The tables and plots; `metrics`: member id -> metrics.jsonl, for curves.png."""
    (out / "sweep.csv").write_text(csv_text(rows))
    (out / "sweep.md").write_text(f"# Sweep\n\nBase and swept values: `sweep.json`.\n\n{markdown(rows, group_log)}")
    if rows:
        plot(rows, keys, experiments, out)
        labels = {r["member"]: ", ".join(f"{k.split('.')[-1]}={r[k]}" for k in keys if k != "seed" and k in r)
                  for r in rows}
        curves(metrics or {}, labels, out)
    (out / "summary.json").write_text(json.dumps({"members": len(rows), "groups": group_log,
                                                  "swept": list(sweep["grid"]) + list(sweep["random"]),
                                                  "seeds": sweep["seeds"]}, indent=2))
