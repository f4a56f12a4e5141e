import ctypes
import ctypes.util
import os
import sys


def _egl_loadable() -> bool:
    try:
        ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
    except OSError:
        return False
    return True


# Offscreen rendering (eval videos) without a display needs EGL, chosen before mujoco loads; only
# where libEGL exists, since mujoco fails to import when MUJOCO_GL names a missing backend.
if "MUJOCO_GL" not in os.environ and _egl_loadable():
    os.environ["MUJOCO_GL"] = "egl"

# One XLA CPU device per core, before jax starts: an MJX step's program keeps about one core
# busy, so on a CPU the trainer shards its worlds over one device per core (train/devices.py,
# docs/performance.md). JAX_NUM_CPU_DEVICES or XLA's own device-count flag set by the user win.
if "JAX_NUM_CPU_DEVICES" not in os.environ and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["JAX_NUM_CPU_DEVICES"] = str(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                                            else os.cpu_count() or 1)

from morpholander_jax.cli import main  # noqa: E402

sys.exit(main())
