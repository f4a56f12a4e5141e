"""Loading experiment files: Python files in experiments/ that define `CONFIG` (a TrainConfig)
or, for sweeps, `SWEEP` (a SweepConfig)."""
from __future__ import annotations

import importlib.util
import pathlib

from morpholander_jax.config import ConfigError


def _load(path: pathlib.Path, name: str, cls):
    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(f"--config {path}: no such file")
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


def load_experiment(path: pathlib.Path):
    from morpholander_jax.train.config import TrainConfig
    return _load(path, "CONFIG", TrainConfig)


def load_sweep(path: pathlib.Path):
    from morpholander_jax.sweep.spec import SweepConfig
    return _load(path, "SWEEP", SweepConfig)
