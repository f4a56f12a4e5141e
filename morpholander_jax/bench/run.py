"""`bench`: the physics benchmark (physics.py), and on request the tick profile (profile.py) and
the env and training throughput (throughput.py, on the shipped gpu experiment's task with this
system), each printed as it finishes; bench.json in `out` holds them all."""
from __future__ import annotations

import dataclasses
import json
import pathlib

from morpholander_jax.bench.physics import format_report, run_bench
from morpholander_jax.system import SystemConfig, Team


def bench(cfg: SystemConfig, world_counts: list[int], steps: int, out: pathlib.Path, *, with_profile: bool = False,
          with_env: bool = False, with_train: bool = False, train_steps: int = 5) -> dict:
    """Run and print the benchmarks; returns the report written to `out`/bench.json."""
    report = run_bench(world_counts, steps, cfg, out)
    print(format_report(report))
    if with_profile:
        from morpholander_jax.bench.profile import format_profile, profile
        team = Team(cfg)
        rows = [r for w in world_counts for r in profile(team, w, steps)]
        print(format_profile(rows))
        report["profile"] = [dataclasses.asdict(r) for r in rows]
    if with_env or with_train:
        from morpholander_jax.bench.throughput import format_perf, run_perf
        from morpholander_jax.experiments import SHIPPED, load_experiment
        base = load_experiment(SHIPPED / "gpu.py")
        base = dataclasses.replace(base, env=dataclasses.replace(base.env, system=cfg))
        perf = run_perf(world_counts, base, steps // 10 or 1, train_steps, with_env, with_train)
        print(format_perf(perf))
        report["perf"] = perf
    if with_profile or with_env or with_train:
        (out / "bench.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out / 'bench.json'}")
    return report
