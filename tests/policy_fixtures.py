"""Policies and run folders for the export and evaluation tests, built from the trainer's parts."""
from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax

from morpholander_jax import policy_numpy
from morpholander_jax.config import to_json
from morpholander_jax.envs.landing import ACTION_LAYOUT, OBS_LAYOUT
from brax.training import types
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import losses as ppo_losses
from morpholander_jax.train.checkpoint import Checkpoints
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.networks import make_team_networks
from morpholander_jax.train.ppo import TrainState

F = 2
OBS = {"state": (F * 9,), "privileged_state": (F * 15 + 2,)}


def fake_run(run: pathlib.Path, seed: int = 0, env_steps: int = 12345) -> tuple[TrainConfig, TrainState, object]:
    """A run folder holding config.json and one checkpoint (no evaluation) of a fresh TrainState
    with a non-trivial (per-follower different) observation normaliser and a policy average
    unlike the trained policy (export must read the average). Returns (cfg, state, nets)."""
    cfg = TrainConfig()
    nets = make_team_networks(F, cfg.ppo.policy_hidden, cfg.ppo.value_hidden)(
        OBS, F * 3, preprocess_observations_fn=running_statistics.normalize)
    k_pol, k_val, k_obs, k_avg = jax.random.split(jax.random.PRNGKey(seed), 4)
    params = ppo_losses.PPONetworkParams(policy=nets.policy_network.init(k_pol), value=nets.value_network.init(k_val))
    norm = running_statistics.init_state({k: specs.Array(v, jnp.dtype("float32")) for k, v in OBS.items()})
    scale = jnp.linspace(0.2, 3.0, F * 9)
    batch = {"state": 0.5 + scale * jax.random.normal(k_obs, (256, F * 9)),
             "privileged_state": jax.random.normal(k_obs, (256, F * 15 + 2))}
    norm = running_statistics.update(norm, batch)
    state = TrainState(optimizer_state=optax.adam(1e-3).init(params), params=params,
                       policy_average=nets.policy_network.init(k_avg),
                       normalizer_params=norm,
                       env_steps=types.UInt64(hi=jnp.uint32(0), lo=jnp.uint32(env_steps)),
                       learning_rate=jnp.float32(cfg.ppo.learning_rate))
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(to_json(cfg))
    ckpts = Checkpoints(run / "checkpoints")
    ckpts.save(env_steps, jax.device_get(state), {"stage": 0, "evals_done": 1, "stage_name": "land"})
    ckpts.close()
    return cfg, state, nets


def linear_policy(path: pathlib.Path, gain: float = 2.0, action_max: float = 1.0, env_config: dict | None = None
                  ) -> policy_numpy.NumpyPolicy:
    """A policy file whose action is exactly tanh(gain * (dx, dy, dz)) * action_max: a saturated
    proportional guidance law written as a relu MLP (relu(x) - relu(-x) = x)."""
    k0 = np.zeros((9, 6))
    k0[:3, :3], k0[:3, 3:] = np.eye(3), -np.eye(3)
    k1 = np.zeros((6, 6))
    k1[:3, :3], k1[3:, :3] = gain * np.eye(3), -gain * np.eye(3)
    header = {"activation": "relu", "n_layers": 2, "obs_layout": list(OBS_LAYOUT), "action_layout": list(ACTION_LAYOUT),
              "action_max": action_max, "policy_hz": 50, "source": {"test": "linear guidance"}}
    if env_config is not None:
        header["env_config"] = env_config
    arrays = {"obs_mean": np.zeros(9), "obs_std": np.ones(9), "layer0_kernel": k0, "layer0_bias": np.zeros(6),
              "layer1_kernel": k1, "layer1_bias": np.zeros(6)}
    policy_numpy.save(path, header, arrays)
    return policy_numpy.NumpyPolicy.load(path)
