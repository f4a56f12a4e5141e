"""MorphoLander in JAX/MJX: a legged MorphoGear leader and Crazyflie followers that land on it.

Importing the package keeps mujoco-mjx's notices about its optional Warp backend, which this
project never uses, off stdout (see `_quiet_imports`).
"""
from morpholander_jax import _quiet_imports

_quiet_imports.install()
