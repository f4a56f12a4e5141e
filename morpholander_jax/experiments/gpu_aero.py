"""GPU size with the aerodynamic effects on: gpu.py plus ground effect,
downwash between the followers, body drag, and per-world wind (up to 1 m/s) with 0.3 m/s gusts."""
from morpholander_jax.config import override
from morpholander_jax.experiments import load_experiment
import pathlib

CONFIG = override(load_experiment(pathlib.Path(__file__).with_name("gpu.py")), [
    "env.system.aero.ground_effect=1.0",
    "env.system.aero.downwash=1.0",
    "env.system.aero.drag=1.0",
    "env.system.aero.wind_speed=1.0",
    "env.system.aero.gust_std=0.3",
])
