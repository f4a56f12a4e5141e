"""Loading experiment files: Python files in experiments/ that define `CONFIG` (a TrainConfig)."""
from __future__ import annotations

import importlib.util
import pathlib

from morpholander_jax.config import ConfigError


def load_experiment(path: pathlib.Path):
    from morpholander_jax.train.config import TrainConfig

    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(f"--config {path}: no such file")
    spec = importlib.util.spec_from_file_location(f"experiment_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ConfigError as exc:
        raise ConfigError(f"--config {path}: {exc}") from None
    cfg = getattr(module, "CONFIG", None)
    if not isinstance(cfg, TrainConfig):
        raise ConfigError(f"--config {path}: must define CONFIG = TrainConfig(...)")
    return cfg
