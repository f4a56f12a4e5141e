"""MorphoLander in JAX/MJX: a legged MorphoGear leader and Crazyflie followers that land on it."""
