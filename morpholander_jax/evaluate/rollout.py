"""Run W trials of one experiment with a policy, in one jitted scan, and record everything.

Each trial is one world of the landing env on a held-out terrain id (odd: never trained on),
with its own randomized masses and rotor lags; it runs for the whole horizon (the env's own
episode end is ignored, so a landing can be watched at rest), and the record is cut at the first
crash by the metrics, not here.
"""
from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers.training import DomainRandomizationVmapWrapper

from morpholander_jax.envs.config import EnvConfig, RewardConfig
from morpholander_jax.envs.landing import LandingEnv
from morpholander_jax.envs.randomization import heldout_terrain_ids, randomization_fn
from morpholander_jax.evaluate.trajectories import Trajectories
from morpholander_jax.leader.levelling import foot_lift
from morpholander_jax.policy_numpy import NumpyPolicy
from morpholander_jax.system import quat_tilt


def policy_params(policy: NumpyPolicy) -> dict:
    """The numpy policy's arrays as a jax pytree (passed to the rollout as an argument, so that
    policies of one architecture share one compiled rollout)."""
    return {"mean": jnp.asarray(policy.mean, jnp.float32), "std": jnp.asarray(policy.std, jnp.float32),
            "layers": [(jnp.asarray(w, jnp.float32), jnp.asarray(b, jnp.float32)) for w, b in policy.layers]}


def architecture(policy: NumpyPolicy) -> tuple:
    """What the forward pass's program depends on: (activation, obs size, action size, action_max)."""
    return policy.header["activation"], policy.obs_size, policy.action_size, float(policy.action_max)


def policy_apply(arch: tuple, n_followers: int, env_action_max: float):
    """(params, obs['state'] [W, F * 9]) -> env action [W, F * 3]: the numpy policy's forward
    pass in jnp for `architecture(policy)`."""
    activation, n_obs, n_act, action_max = arch
    act = {"swish": jax.nn.swish, "tanh": jnp.tanh, "relu": jax.nn.relu}[activation]
    scale = action_max / env_action_max

    def apply(params, obs: jax.Array) -> jax.Array:
        x = (obs.reshape(obs.shape[:-1] + (n_followers, n_obs)) - params["mean"]) / params["std"]
        layers = params["layers"]
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < len(layers) - 1:
                x = act(x)
        a = jnp.tanh(x[..., :n_act]) * scale
        return a.reshape(obs.shape[:-1] + (n_followers * n_act,))

    return apply


@functools.lru_cache(maxsize=8)
def _rollout(cfg: EnvConfig, arch: tuple, trials: int, seed: int, steps: int):
    """(env, held-out ids, reset key, jitted (params, keys) -> record) for one protocol setting,
    kept so that every policy of one architecture (a sweep's members) reuses one compile."""
    env = LandingEnv(cfg)
    team = env.team
    F = env.n_followers
    ids = heldout_terrain_ids(seed, trials)
    key = jax.random.PRNGKey(seed)
    k_model, k_reset = jax.random.split(key)
    randomize = randomization_fn(env, terrain_ids=ids)
    worlds = DomainRandomizationVmapWrapper(env, lambda sys: randomize(sys, jax.random.split(k_model, trials)))
    act = policy_apply(arch, F, cfg.task.action_max)
    pad_of = jnp.asarray(env.assigned_pad)

    def record(state):
        def one(ts, tick, scenario, hold, metrics):
            s = team.sensors(ts.data)
            q = team.leader_quat(ts.data)
            hover = env.hover_at(tick, scenario, hold)
            return dict(pos=s.pos, vel=s.vel, pad=team.pad_pos(ts.data)[pad_of],
                        target=env.landing_points(ts.data, hover), hover=hover,
                        crash=metrics["crash"] > 0, blowup=metrics["blowup"] > 0, leader_quat=q,
                        leader_tilt=quat_tilt(q), leg_x=foot_lift(cfg.system.levelling, ts.level.x),
                        qpos=ts.data.qpos)
        info = state.info
        return jax.vmap(one)(state.pipeline_state, info["tick"], info["scenario"], info["hold"], state.metrics)

    @jax.jit
    def rollout(params, keys):
        state = worlds.reset(keys)

        def body(state, _):
            state = worlds.step(state, act(params, state.obs["state"]))
            return state, record(state)

        _, rec = jax.lax.scan(body, state, None, length=steps)
        first = record(state)
        return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b], axis=0), first, rec)

    return env, ids, k_reset, rollout


def run_trials(cfg: EnvConfig, policy: NumpyPolicy, trials: int, seed: int, seconds: float) -> Trajectories:
    """`trials` worlds of `cfg`'s scenario for `seconds`, driven by `policy`."""
    steps = int(round(seconds * cfg.task.policy_hz))
    cfg = dataclasses.replace(cfg, reward=RewardConfig())  # nothing recorded depends on the weights
    env, ids, k_reset, rollout = _rollout(cfg, architecture(policy), trials, seed, steps)
    rec = jax.device_get(rollout(policy_params(policy), jax.random.split(k_reset, trials)))
    rec = {k: np.swapaxes(np.asarray(v), 0, 1) for k, v in rec.items()}  # [T, W, ...] -> [W, T, ...]
    return Trajectories(**rec, terrain_ids=ids, dt=env.policy_dt, rest_z=env.rest_z, pad_half=env.pad_half,
                        land_height=cfg.task.land_height, land_speed=cfg.task.land_speed)
