"""Test set-up: offscreen rendering, and jax's persistent compilation cache only on request.

The persistent cache is off by default: on the 2-core CPU machines this project is tested on,
loading brax PPO's cached CPU executables segfaulted inside jax's cache reader (full-suite and
clean-clone runs; XLA:CPU also logs that the cached code's target features, +prefer-no-gather,
are "not supported on the host machine"). Set MORPHOLANDER_JAX_CACHE=<dir> to turn it on, for
this process and the subprocesses tests start (`cache_env`), where it works.
"""
import ctypes.util
import gc
import os

if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"  # as the CLI does: offscreen rendering without a display

# The suite compiles far more than it runs: at XLA:CPU's optimisation level 1 the landing env's
# step compiles in 28-29 s instead of 35-40 s (9 worlds, 2 cores) and runs 17-30 % slower.
# Subprocesses that tests start inherit it through os.environ.
FAST_COMPILE = "--xla_backend_optimization_level=1"
if FAST_COMPILE not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {FAST_COMPILE}".strip()

# One CPU device here and in every subprocess a test starts (the CLI would take one per core),
# so a run in a subprocess is the same program as the run in this process.
os.environ.setdefault("JAX_NUM_CPU_DEVICES", "1")

import jax  # noqa: E402
import pytest  # noqa: E402

CACHE = os.environ.get("MORPHOLANDER_JAX_CACHE")
if CACHE:
    os.makedirs(CACHE, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def cache_env(**extra) -> dict:
    """os.environ for a test's subprocess, with the persistent cache where it is on."""
    env = dict(os.environ, **extra)
    if CACHE:
        env.update(JAX_COMPILATION_CACHE_DIR=CACHE, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.5",
                   JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    return env


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program when a test module ends. A full suite otherwise keeps every
    module's XLA executables alive (jit caches, the eval rollout and sweep trainer caches) and
    XLA:CPU segfaulted compiling a later test (a clean-clone run, 2 cores, 24 GiB)."""
    yield
    from morpholander_jax.evaluate.rollout import _rollout
    from morpholander_jax.train.run import trainer_for
    _rollout.cache_clear()
    trainer_for.cache_clear()
    jax.clear_caches()
    gc.collect()


# The longest modules first, so that two xdist workers (pyproject's addopts) finish together.
_FIRST = ("test_train_run.py", "test_sweep.py", "test_aero.py", "test_team.py", "test_env.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(_FIRST)))
