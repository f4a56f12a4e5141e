"""Learning curve of a run from its metrics.jsonl."""
from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from morpholander_jax.train.logger import read_metrics  # noqa: E402

PANELS = (("eval/episode_reward", "episode return"), ("eval/episode_landing_error_cm", "landing error [cm]"),
          ("eval/episode_success", "success rate"), ("eval/episode_crash", "crash rate"))


def learning_curve(run: pathlib.Path, out: pathlib.Path | None = None, panels=PANELS) -> pathlib.Path:
    """panels: (metrics key, title) per panel; rows without the first key are skipped."""
    rows = [r for r in read_metrics(pathlib.Path(run) / "metrics.jsonl") if panels[0][0] in r]
    out = out or pathlib.Path(run) / "learning_curve.png"
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels):
        ax.plot([r["step"] for r in rows if key in r], [r[key] for r in rows if key in r], marker="o")
        ax.set_xlabel("env steps")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
