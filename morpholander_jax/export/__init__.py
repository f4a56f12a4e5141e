"""Take a trained policy out of JAX: a numpy `.npz` (see `policy_numpy`) and an ONNX graph."""
from morpholander_jax.export.from_run import export_run, load_run_config, policy_arrays, run_policy

__all__ = ["export_run", "load_run_config", "policy_arrays", "run_policy"]
