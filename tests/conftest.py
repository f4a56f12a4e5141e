"""Test set-up: persistent XLA compilation cache (compiles dominate CPU test time)."""
import ctypes.util
import os
import pathlib

if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"  # as the CLI does: offscreen rendering without a display

import jax  # noqa: E402

_CACHE = pathlib.Path(os.environ.get("MORPHOLANDER_JAX_CACHE", pathlib.Path(__file__).parent.parent / ".jax_cache"))
_CACHE.mkdir(parents=True, exist_ok=True)
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
