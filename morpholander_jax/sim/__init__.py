"""Simulation layer: MJCF models, scene assembly, name-based indices, terrain, MJX stepping."""
