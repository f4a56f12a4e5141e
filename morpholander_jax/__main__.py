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

from morpholander_jax.cli import main  # noqa: E402

sys.exit(main())
