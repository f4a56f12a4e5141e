"""The exported follower policy in plain numpy: load a policy `.npz` and act, no JAX needed.

File format (version 1), one `.npz`:
- `header`: uint8 bytes of a JSON object: format, version, activation, obs_layout (9 names),
  action_layout (3 names), action_max (m/s), n_layers, output rule, and where it came from.
- `obs_mean`, `obs_std` [9]: the observation normaliser (pooled over followers).
- `layer{i}_kernel` [in, out], `layer{i}_bias` [out] for i < n_layers; the activation follows
  every layer but the last. The last layer gives 6 values: 3 locations, then 3 scales of brax's
  tanh-Normal; the deterministic action is tanh(location) * action_max.

Usage: `NumpyPolicy.load("policy.npz").act(obs)` with obs [..., 9] (one follower's Delta s, or a
batch) -> velocity set-points [..., 3] in m/s.
"""
from __future__ import annotations

import json
import os
import pathlib
import zipfile

import numpy as np

from morpholander_jax.files import atomic_write

FORMAT = "morpholander-policy"
VERSION = 1
ACTIVATIONS = ("swish", "tanh", "relu")


class PolicyFileError(ValueError):
    """A policy file that cannot be used; the message says what is wrong with it."""


def _activation(name: str):
    if name == "swish":
        return lambda x: x * (0.5 * (1.0 + np.tanh(0.5 * x)))  # x * sigmoid(x), overflow-free
    if name == "tanh":
        return np.tanh
    return lambda x: np.maximum(x, 0.0)


def check(header: dict, arrays: dict, where: str = "policy") -> None:
    """Raise PolicyFileError naming the first inconsistency of a policy's header and arrays."""
    if header.get("format") != FORMAT:
        raise PolicyFileError(f"{where}: not a {FORMAT} file (format {header.get('format')!r})")
    if header.get("version") != VERSION:
        raise PolicyFileError(f"{where}: format version {header.get('version')!r}, this reader reads {VERSION}")
    if header.get("activation") not in ACTIVATIONS:
        raise PolicyFileError(f"{where}: unknown activation {header.get('activation')!r}")
    n_obs, n_act = len(header.get("obs_layout", ())), len(header.get("action_layout", ()))
    n = header.get("n_layers")
    if not isinstance(n, int) or n < 1:
        raise PolicyFileError(f"{where}: n_layers must be a positive integer, got {n!r}")
    expected = ["obs_mean", "obs_std"] + [f"layer{i}_{p}" for i in range(n) for p in ("kernel", "bias")]
    missing = [k for k in expected if k not in arrays]
    if missing:
        raise PolicyFileError(f"{where}: missing arrays {', '.join(missing)}")
    for k in ("obs_mean", "obs_std"):
        if arrays[k].shape != (n_obs,):
            raise PolicyFileError(f"{where}: {k} has shape {arrays[k].shape}, the obs layout needs ({n_obs},)")
    if not np.all(arrays["obs_std"] > 0):
        raise PolicyFileError(f"{where}: obs_std must be positive")
    width = n_obs
    for i in range(n):
        w, b = arrays[f"layer{i}_kernel"], arrays[f"layer{i}_bias"]
        if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
            raise PolicyFileError(f"{where}: layer{i} has kernel {w.shape} and bias {b.shape}, its input is {width} wide")
        width = w.shape[1]
    if width != 2 * n_act:
        raise PolicyFileError(f"{where}: the last layer gives {width} values, {n_act} actions need {2 * n_act}")
    for k in expected:
        if not np.all(np.isfinite(arrays[k])):
            raise PolicyFileError(f"{where}: {k} holds NaN or inf")


def save(path: str | os.PathLike, header: dict, arrays: dict) -> pathlib.Path:
    """Check, then write atomically (a temporary file renamed into place): a failed save leaves
    any existing file at `path` untouched."""
    path = pathlib.Path(path)
    header = dict(header, format=FORMAT, version=VERSION)
    arrays = {k: np.asarray(v, np.float32) for k, v in arrays.items()}
    check(header, arrays, str(path))
    with atomic_write(path) as f:
        np.savez(f, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)
    return path


class NumpyPolicy:
    """The deterministic follower policy: obs [..., 9] -> velocity set-point [..., 3] (m/s)."""

    def __init__(self, header: dict, arrays: dict):
        check(header, arrays)
        self.header = header
        self.mean = arrays["obs_mean"].astype(np.float64)
        self.std = arrays["obs_std"].astype(np.float64)
        self.layers = [(arrays[f"layer{i}_kernel"].astype(np.float64), arrays[f"layer{i}_bias"].astype(np.float64))
                       for i in range(header["n_layers"])]
        self.act_fn = _activation(header["activation"])
        self.action_max = float(header["action_max"])
        self.obs_size = len(header["obs_layout"])
        self.action_size = len(header["action_layout"])

    @classmethod
    def load(cls, path: str | os.PathLike) -> "NumpyPolicy":
        path = pathlib.Path(path)
        if not path.is_file():
            raise PolicyFileError(f"{path}: no such file")
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
            raise PolicyFileError(f"{path}: not a readable .npz (truncated or corrupt: {e})") from None
        if "header" not in arrays:
            raise PolicyFileError(f"{path}: no header array")
        try:
            header = json.loads(arrays.pop("header").tobytes().decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise PolicyFileError(f"{path}: header is not JSON ({e})") from None
        if not isinstance(header, dict):
            raise PolicyFileError(f"{path}: header is not a JSON object")
        check(header, arrays, str(path))
        return cls(header, arrays)

    def location(self, obs: np.ndarray) -> np.ndarray:
        """The pre-tanh action mean [..., 3] for obs [..., 9]."""
        obs = np.asarray(obs, np.float64)
        if obs.shape[-1:] != (self.obs_size,):
            raise ValueError(f"obs must end in {self.obs_size} values (one follower's Delta s), got shape {obs.shape}")
        x = (obs - self.mean) / self.std
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = self.act_fn(x)
        return x[..., :self.action_size]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Velocity set-points [..., 3] in m/s, each axis within +-action_max."""
        return np.tanh(self.location(obs)) * self.action_max
