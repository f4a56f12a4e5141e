"""Loading experiment files: Python files that define `CONFIG` (a TrainConfig) or, for sweeps,
`SWEEP` (a SweepConfig).

The shipped experiments are the other files of this folder (cpu.py, gpu.py, ...). They are
package data, so `--config` accepts either a path to any experiment file or the bare name of a
shipped one (`gpu`, `sweep_cpu.py`), and `train` without `--config` finds its defaults here from
any working directory.
"""
from __future__ import annotations

import importlib.util
import pathlib

from morpholander_jax.config import ConfigError

SHIPPED = pathlib.Path(__file__).resolve().parent


def shipped_names() -> list[str]:
    """Names of the shipped experiment files, without .py."""
    return sorted(p.stem for p in SHIPPED.glob("*.py") if p.name != "__init__.py")


def default_experiment(backend: str) -> pathlib.Path:
    """`train`'s experiment when --config is left out: gpu.py on a GPU backend, else cpu.py."""
    return SHIPPED / ("gpu.py" if backend == "gpu" else "cpu.py")


def resolve(path: str | pathlib.Path) -> pathlib.Path:
    """`path` where it is a file; else, for a bare name, the shipped experiment of that name.

    A file in the working directory wins over a shipped experiment of the same name."""
    path = pathlib.Path(path)
    if path.is_file():
        return path
    name = path.stem if path.suffix == ".py" else path.name
    if path.parent == pathlib.Path(".") and name in shipped_names():
        return SHIPPED / f"{name}.py"
    raise ConfigError(f"--config {path}: no such file (shipped experiments: {', '.join(shipped_names())})")


def _load(path: pathlib.Path, name: str, cls):
    path = resolve(path)
    spec = importlib.util.spec_from_file_location(f"experiment_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ConfigError as exc:
        raise ConfigError(f"--config {path}: {exc}") from None
    value = getattr(module, name, None)
    if not isinstance(value, cls):
        raise ConfigError(f"--config {path}: must define {name} = {cls.__name__}(...)")
    return value


def load_experiment(path: str | pathlib.Path):
    from morpholander_jax.train.config import TrainConfig
    return _load(path, "CONFIG", TrainConfig)


def load_sweep(path: str | pathlib.Path):
    from morpholander_jax.sweep.spec import SweepConfig
    return _load(path, "SWEEP", SweepConfig)
