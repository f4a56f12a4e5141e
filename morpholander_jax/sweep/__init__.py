"""Hyperparameter sweeps (issue D): specs, batched training of members, tables."""
