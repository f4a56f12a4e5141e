"""Command line: `python -m morpholander_jax {train,eval,export,sweep,bench,demo} ...`.

Bad input gets a one-line error naming what is wrong and exit status 2, before any work (for
`train --resume` and `export`: a run folder none of whose checkpoints restores). `train` that
cannot write (a full disk): one line naming the path, exit status 1; stopped by SIGINT or SIGTERM:
a checkpoint where it stopped, one line, exit status 130 or 143.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import pathlib
import sys

from morpholander_jax.config import ConfigError, override, to_json, validate


SWEEP_HELP = """Train every member of a sweep (an experiment file defining SWEEP: grid, random draws, seeds),
evaluate each with the eval protocol, and write sweep.csv, sweep.md and sweep.png.

Batched keys (members differing only in these train together, vmapped in one XLA program;
the curriculum's too: its stage and start values are traced per member):
  {batched}
Grouping keys: every other key changes the program (array shapes, networks, world counts,
scenario), e.g. {grouping};
members differing there train one group after another in this process.
Running a sweep again into the same --out resumes it: finished members are skipped, trained ones
(listed in groups.json) only evaluated."""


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


def _checkpoint(text: str):
    from morpholander_jax.train.checkpoint import parse_selection  # jax-free
    try:
        return parse_selection(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--checkpoint ")) from None


def _shipped(kind: str) -> str:
    """The shipped experiment names of `kind` ("train" or "sweep"), for --config's help."""
    from morpholander_jax.experiments import shipped_names
    return ", ".join(n for n in shipped_names() if n.startswith("sweep_") == (kind == "sweep"))


def _batched_keys() -> str:
    from morpholander_jax.train.config import BATCHED_KEYS  # jax-free: keeps --help fast
    return ", ".join(BATCHED_KEYS)


def _grouping_keys() -> str:
    from morpholander_jax.train.config import GROUPING_EXAMPLES
    return ", ".join(GROUPING_EXAMPLES)


# `--set a=1 b=2` and `--set a=1 --set b=2` both give [a=1, b=2]; no command has positionals to swallow
_SET = dict(action="extend", nargs="+", default=[], metavar="KEY=VALUE")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="morpholander_jax", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    common = _Parser(add_help=False)
    common.add_argument("--set", **_SET,
                        help="override a SystemConfig field, dotted (e.g. levelling.raise_step=5)")
    b = sub.add_parser("bench", parents=[common], help="physics steps/s vs world count, and the C MuJoCo baseline")
    b.add_argument("--worlds", type=_world_counts, default=[1, 16, 64, 256], help="comma-separated world counts")
    b.add_argument("--steps", type=_positive(int), default=500, help="physics ticks per timed rollout")
    b.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/bench"))
    b.add_argument("--profile", action="store_true",
                   help="also where a tick's time goes: bare mjx.step, without contacts, without constraints, 1 solver iteration")
    b.add_argument("--env", action="store_true", help="also the landing env's steps/s (randomized worlds, random actions)")
    b.add_argument("--train", action="store_true",
                   help="also PPO's sustained env steps/s and training compile time (the gpu experiment's task)")
    b.add_argument("--train-steps", type=_positive(int), default=5, help="training steps per timed PPO epoch")
    d = sub.add_parser("demo", parents=[common], help="scripted landing on uneven terrain, with plots")
    d.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/demo"))
    d.add_argument("--seconds", type=_positive(float), default=10.0)
    d.add_argument("--seed", type=int, default=None,
                   help="terrain seed (default: a terrain with a bump under one of the leader's feet, which "
                        "levelling lifts; see morpholander_jax/demo.py)")
    t = sub.add_parser("train", help="train the follower policy with PPO (see morpholander_jax/experiments/)")
    t.add_argument("--config", type=pathlib.Path, default=None,
                   help=f"experiment file defining CONFIG, or a shipped experiment's name ({_shipped('train')}); "
                        "default: gpu on a GPU, else cpu")
    t.add_argument("--out", type=pathlib.Path, default=None, help="run folder (default runs/<config name>)")
    t.add_argument("--set", **_SET,
                   help="override a TrainConfig field, dotted (e.g. ppo.num_envs=4096, env.task.scenario=uneven)")
    t.add_argument("--resume", type=pathlib.Path, default=None, metavar="RUN",
                   help="continue the run in RUN from its latest checkpoint, with its saved config "
                        "(a finished run is left as it is)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    e = sub.add_parser("eval", help="the paper's landing experiments for a policy, with results, plots and video")
    e.add_argument("--policy", type=pathlib.Path, required=True, help="policy .npz, or a run folder (see --checkpoint)")
    e.add_argument("--checkpoint", type=_checkpoint, default="best",
                   help="a run folder's checkpoint: best (by the evaluation's landing metrics), latest, or an env step")
    e.add_argument("--experiment", choices=("even", "uneven", "relocated", "all"), default="all")
    e.add_argument("--trials", type=_positive(int), default=16, help="trials per experiment")
    e.add_argument("--seed", type=int, default=1, help="evaluation seed: held-out terrain ids and start states")
    e.add_argument("--rest-s", type=_positive(float), default=1.0, help="seconds resting on the pad for a touchdown")
    e.add_argument("--out", type=pathlib.Path, default=None, help="output folder (default <run>/eval or runs/eval)")
    e.add_argument("--set", **_SET,
                   help="override an EnvConfig field, dotted (e.g. task.start_distance=2.0, randomize.mass=0.2, "
                        "system.n_followers=3)")
    e.add_argument("--no-video", action="store_true", help="skip the GIFs")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    w = sub.add_parser("sweep", help="train many configurations at once and rank them with the eval protocol",
                       description=SWEEP_HELP.format(batched=_batched_keys(), grouping=_grouping_keys()),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    w.add_argument("--config", type=pathlib.Path, required=True,
                   help=f"experiment file defining SWEEP, or a shipped sweep's name ({_shipped('sweep')})")
    w.add_argument("--out", type=pathlib.Path, default=None, help="sweep folder (default runs/<config name>)")
    w.add_argument("--set", **_SET,
                   help="override a SweepConfig field, dotted (e.g. seeds=3, base.ppo.num_envs=64, protocol.trials=4)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    x = sub.add_parser("export", help="write a run's policy as numpy .npz (and ONNX, and C for the Crazyflie)")
    x.add_argument("--run", type=pathlib.Path, required=True, help="run folder")
    x.add_argument("--out", type=pathlib.Path, default=None, help="policy .npz (default <run>/policy.npz)")
    x.add_argument("--checkpoint", type=_checkpoint, default="best",
                   help="best (by the evaluation's landing metrics; default), latest, or an env step")
    x.add_argument("--no-onnx", action="store_true", help="skip the .onnx written next to the .npz")
    x.add_argument("--no-c", action="store_true", help="skip the C source (.c and .h) written next to the .npz")
    return p


def _os_error(exc: OSError) -> str:
    """`path: reason` of an OSError, one line."""
    if exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return " ".join(str(exc).split())


def _fail(command: str, message) -> int:
    print(f"morpholander_jax {command}: error: {message}", file=sys.stderr)
    return 2


def _train(args) -> int:
    import jax

    from morpholander_jax.config import from_dict
    from morpholander_jax.experiments import default_experiment, load_experiment
    from morpholander_jax.train.config import TrainConfig
    from morpholander_jax.train.plan import plan
    from morpholander_jax.train.run import NotResumable, Stopped, check_run, train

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
            path = args.config or default_experiment(jax.default_backend())
            cfg = override(load_experiment(path), args.set)
            out = args.out or pathlib.Path("runs") / path.stem
            if (out / "checkpoints").exists() and any((out / "checkpoints").iterdir()):
                return _fail("train", f"--out {out} already holds checkpoints; use --resume {out} or another --out")
        validate(cfg)
        plan(cfg)
        _, done = check_run(cfg, out, args.resume is not None)
    except (ConfigError, ValueError, json.JSONDecodeError) as exc:
        return _fail("train", exc)
    if done is not None:
        print(f"morpholander_jax train: {out} finished already at {done['env_steps']} env steps "
              "(final.json); nothing changed", file=sys.stderr)
        return 0
    try:
        summary = train(cfg, out, resume=args.resume is not None, show_progress=not args.no_progress)
    except NotResumable as exc:
        return _fail("train", exc)
    except Stopped as exc:  # SIGINT, SIGTERM: checkpointed where it stopped
        print(f"morpholander_jax train: {exc}", file=sys.stderr)
        return exc.exit_status
    except OSError as exc:  # a write failed (a full disk): the checkpoints before it are intact
        print(f"morpholander_jax train: error: {_os_error(exc)}", file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2))
    print(f"wrote {out}")
    return 0


def _load_policy(path: pathlib.Path, checkpoint):
    from morpholander_jax.policy_numpy import NumpyPolicy
    if path.is_dir():
        from morpholander_jax.export import run_policy
        policy = run_policy(path, checkpoint)
        print(f"policy of {path}: checkpoint {policy.header['source']['checkpoint']} "
              f"({policy.header['source']['selected']})")
        return policy
    return NumpyPolicy.load(path)


def _eval(args) -> int:
    from morpholander_jax.evaluate.protocol import EXPERIMENTS, Protocol, check
    from morpholander_jax.policy_numpy import PolicyFileError

    experiments = EXPERIMENTS if args.experiment == "all" else (args.experiment,)
    protocol = Protocol(experiments=experiments, trials=args.trials, seed=args.seed, rest_s=args.rest_s,
                        video=not args.no_video, overrides=tuple(args.set))
    try:
        policy = _load_policy(args.policy, args.checkpoint)
        check(policy, protocol)
    except (ConfigError, ValueError, PolicyFileError, FileNotFoundError) as exc:
        return _fail("eval", exc)
    out = args.out or (args.policy / "eval" if args.policy.is_dir() else pathlib.Path("runs/eval"))
    from morpholander_jax.evaluate.protocol import evaluate
    from morpholander_jax.evaluate.report import results_table
    results = evaluate(policy, str(args.policy), protocol, out, show_progress=not args.no_progress)
    print(results_table(results))
    print(f"wrote {out}")
    return 0


def _export(args) -> int:
    from morpholander_jax.export import export_run
    from morpholander_jax.policy_numpy import PolicyFileError

    out = args.out or args.run / "policy.npz"
    if out.suffix != ".npz":
        return _fail("export", f"--out {out}: must end in .npz")
    onnx_out = None if args.no_onnx else out.with_suffix(".onnx")
    c_out = None if args.no_c else out.with_suffix(".c")
    try:
        header = export_run(args.run, out, args.checkpoint, onnx_out, c_out)
    except (ValueError, PolicyFileError, FileNotFoundError) as exc:
        return _fail("export", exc)
    source = header["source"]
    written = [out] + [p for p in (onnx_out, c_out, c_out and c_out.with_suffix(".h")) if p]
    print(f"wrote {', '.join(map(str, written))} (checkpoint {source['checkpoint']}: {source['selected']})")
    return 0


def _sweep(args) -> int:
    from morpholander_jax.experiments import load_sweep
    from morpholander_jax.sweep.run import check_folder, groups

    try:
        sweep = override(load_sweep(args.config), args.set)
        validate(sweep)
        out = args.out or pathlib.Path("runs") / args.config.stem
        check_folder(sweep, out)
        plan_groups = groups(sweep)
    except (ConfigError, ValueError) as exc:
        return _fail("sweep", exc)
    print(f"{sum(map(len, plan_groups))} members in {len(plan_groups)} batched group(s) of "
          f"{', '.join(str(len(g)) for g in plan_groups)}")
    from morpholander_jax.sweep.report import markdown
    from morpholander_jax.sweep.run import run_sweep
    rows = run_sweep(sweep, out, show_progress=not args.no_progress)
    print(markdown(rows, []).split("\n\n")[0])
    print(f"wrote {out}")
    return 0


def _system_config(args):
    """The SystemConfig of `bench` and `demo`: the defaults with `--set`, validated."""
    from morpholander_jax.system import SystemConfig  # heavy imports after argument checks
    cfg = override(SystemConfig(), args.set)
    validate(cfg)
    return cfg


def _bench(args) -> int:
    try:
        cfg = _system_config(args)
    except (ConfigError, ValueError) as exc:
        return _fail("bench", exc)
    from morpholander_jax.bench.run import bench
    bench(cfg, args.worlds, args.steps, args.out, with_profile=args.profile, with_env=args.env,
          with_train=args.train, train_steps=args.train_steps)
    return 0


def _demo(args) -> int:
    try:
        cfg = _system_config(args)
    except (ConfigError, ValueError) as exc:
        return _fail("demo", exc)
    from morpholander_jax.demo import DEMO_SEED, run_demo
    summary = run_demo(args.out, args.seconds, DEMO_SEED if args.seed is None else args.seed, cfg)
    (args.out / "config.json").write_text(to_json(cfg))
    print(json.dumps(summary, indent=2))
    return 0


# mujoco-mjx's import prints these on stdout where its optional Warp backend is not installed;
# this project runs MJX's JAX implementation, so they are noise to every command.
WARP_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")


def import_quietly(module: str, notices: tuple[str, ...] = WARP_NOTICES) -> None:
    """Import `module` with stdout captured, then write back every captured line but `notices`."""
    if module in sys.modules:
        return
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            importlib.import_module(module)
    finally:
        sys.stdout.write("".join(line for line in captured.getvalue().splitlines(keepends=True)
                                 if not line.startswith(notices)))


def main(argv: list[str] | None = None) -> int:
    import_quietly("mujoco.mjx.warp")  # before anything imports mujoco.mjx, which imports it
    args = build_parser().parse_args(argv)
    commands = {"train": _train, "eval": _eval, "export": _export, "sweep": _sweep, "bench": _bench, "demo": _demo}
    return commands[args.command](args)
