"""Command line: `python -m morpholander_jax {bench,demo} ...`.

Bad input gets a one-line error naming what is wrong and exit status 2, before any work.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

from morpholander_jax.config import ConfigError, override, to_json, validate


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _world_counts(text: str) -> list[int]:
    try:
        counts = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--worlds must be comma-separated integers, got {text!r}") from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"--worlds needs positive counts, got {text!r}")
    return counts


def _positive(cast):
    """An argparse type: `cast(text)` that must be > 0."""
    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {cast.__name__}, got {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"expected a positive {cast.__name__}, got {value}")
        return value
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="morpholander_jax", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    common = _Parser(add_help=False)
    common.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a SystemConfig field, dotted (e.g. levelling.raise_step=5)")
    b = sub.add_parser("bench", parents=[common], help="physics steps/s vs world count, and the C MuJoCo baseline")
    b.add_argument("--worlds", type=_world_counts, default=[1, 16, 64, 256], help="comma-separated world counts")
    b.add_argument("--steps", type=_positive(int), default=500, help="physics ticks per timed rollout")
    b.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/bench"))
    d = sub.add_parser("demo", parents=[common], help="scripted landing on uneven terrain, with plots")
    d.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/demo"))
    d.add_argument("--seconds", type=_positive(float), default=10.0)
    d.add_argument("--seed", type=int, default=0)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from morpholander_jax.system import SystemConfig  # heavy imports after argument checks

    try:
        cfg = override(SystemConfig(), args.set)
        validate(cfg)
    except (ConfigError, ValueError) as exc:
        print(f"morpholander_jax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    if args.command == "bench":
        from morpholander_jax.bench import format_report, run_bench
        report = run_bench(args.worlds, args.steps, cfg, args.out)
        print(format_report(report))
        print(f"wrote {args.out / 'bench.json'}")
    elif args.command == "demo":
        from morpholander_jax.demo import run_demo
        summary = run_demo(args.out, args.seconds, args.seed, cfg)
        (args.out / "config.json").write_text(to_json(cfg))
        print(json.dumps(summary, indent=2))
    return 0
