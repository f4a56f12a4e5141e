"""A run's learning curve as a short markdown table (plain Python: runs before the project's
dependencies are importable): python3 scripts/gpu/curve.py RUN/metrics.jsonl"""
import json
import pathlib
import sys

COLUMNS = (("step", "env steps", "{:.0f}"), ("wall_s", "wall s", "{:.0f}"),
           ("eval/episode_reward", "eval return", "{:.0f}"),
           ("eval/episode_landing_error_cm", "landing error cm", "{:.2f}"),
           ("eval/episode_landed_fraction", "landed", "{:.2f}"), ("eval/episode_crash", "crash", "{:.2f}"))


def main(path: str) -> None:
    p = pathlib.Path(path)
    if not p.is_file():
        print(f"(no {p})")
        return
    rows = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
    print("| " + " | ".join(c[1] for c in COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for r in rows:
        print("| " + " | ".join(f.format(r[k]) if isinstance(r.get(k), (int, float)) else "-" for k, _, f in COLUMNS)
              + " |")


if __name__ == "__main__":
    main(sys.argv[1])
