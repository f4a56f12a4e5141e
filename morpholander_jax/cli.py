"""Command line: `python -m morpholander_jax {train,bench,demo} ...`.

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
    t = sub.add_parser("train", help="train the follower policy with brax PPO (see experiments/)")
    t.add_argument("--config", type=pathlib.Path, default=None,
                   help="experiment file defining CONFIG (default: experiments/gpu.py on a GPU, else cpu.py)")
    t.add_argument("--out", type=pathlib.Path, default=None, help="run folder (default runs/<config name>)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TrainConfig field, dotted (e.g. ppo.num_envs=4096, env.task.scenario=uneven)")
    t.add_argument("--resume", type=pathlib.Path, default=None, metavar="RUN",
                   help="continue the run in RUN from its latest checkpoint, with its saved config")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _fail(command: str, message) -> int:
    print(f"morpholander_jax {command}: error: {message}", file=sys.stderr)
    return 2


def _train(args) -> int:
    import jax

    from morpholander_jax.config import from_dict
    from morpholander_jax.experiments import load_experiment
    from morpholander_jax.train.config import TrainConfig
    from morpholander_jax.train.run import check_devices, plan

    try:
        if args.resume is not None:
            if args.set or args.config:
                return _fail("train", "--resume uses the run's saved config; drop --config and --set")
            saved = args.resume / "config.json"
            if not saved.is_file():
                return _fail("train", f"--resume {args.resume}: no config.json there")
            cfg = from_dict(TrainConfig, json.loads(saved.read_text()))
            out = args.resume
        else:
            path = args.config or pathlib.Path("experiments") / ("gpu.py" if jax.default_backend() == "gpu" else "cpu.py")
            cfg = override(load_experiment(path), args.set)
            out = args.out or pathlib.Path("runs") / path.stem
            if (out / "checkpoints").exists() and any((out / "checkpoints").iterdir()):
                return _fail("train", f"--out {out} already holds checkpoints; use --resume {out} or another --out")
        validate(cfg)
        plan(cfg)
        check_devices(cfg)
    except (ConfigError, ValueError, json.JSONDecodeError) as exc:
        return _fail("train", exc)
    from morpholander_jax.train.run import train
    summary = train(cfg, out, resume=args.resume is not None, show_progress=not args.no_progress)
    print(json.dumps(summary, indent=2))
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "train":
        return _train(args)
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
