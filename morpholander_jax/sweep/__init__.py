"""Hyperparameter sweeps: specs, batched training of members, tables."""
