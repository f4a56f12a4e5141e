"""Run W trials of one experiment with a policy, in one jitted scan, and record everything.

Each trial is one world of the landing env on a held-out terrain id (odd: never trained on),
with its own randomized masses and rotor lags; it runs for the whole horizon (the env's own
episode end is ignored, so a landing can be watched at rest), and the record is cut at the first
crash by the metrics, not here.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers.training import DomainRandomizationVmapWrapper

from morpholander_jax.envs.config import EnvConfig
from morpholander_jax.envs.landing import LandingEnv
from morpholander_jax.envs.wrappers import heldout_terrain_ids, randomization_fn
from morpholander_jax.evaluate.trajectories import Trajectories
from morpholander_jax.policy_numpy import NumpyPolicy
from morpholander_jax.system.team import quat_tilt


def jax_policy(policy: NumpyPolicy, n_followers: int, env_action_max: float):
    """The numpy policy's forward pass in jnp: obs['state'] [W, F * 9] -> env action [W, F * 3]."""
    mean, std = jnp.asarray(policy.mean, jnp.float32), jnp.asarray(policy.std, jnp.float32)
    layers = [(jnp.asarray(w, jnp.float32), jnp.asarray(b, jnp.float32)) for w, b in policy.layers]
    act = {"swish": jax.nn.swish, "tanh": jnp.tanh, "relu": jax.nn.relu}[policy.header["activation"]]
    n_act = policy.action_size
    scale = policy.action_max / env_action_max

    def apply(obs: jax.Array) -> jax.Array:
        x = (obs.reshape(obs.shape[:-1] + (n_followers, policy.obs_size)) - mean) / std
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < len(layers) - 1:
                x = act(x)
        a = jnp.tanh(x[..., :n_act]) * scale
        return a.reshape(obs.shape[:-1] + (n_followers * n_act,))

    return apply


def run_trials(cfg: EnvConfig, policy: NumpyPolicy, trials: int, seed: int, seconds: float) -> Trajectories:
    """`trials` worlds of `cfg`'s scenario for `seconds`, driven by `policy`."""
    env = LandingEnv(cfg)
    team = env.team
    F = env.n_followers
    ids = heldout_terrain_ids(seed, trials)
    key = jax.random.PRNGKey(seed)
    k_model, k_reset = jax.random.split(key)
    randomize = randomization_fn(env, terrain_ids=ids)
    worlds = DomainRandomizationVmapWrapper(env, lambda sys: randomize(sys, jax.random.split(k_model, trials)))
    act = jax_policy(policy, F, cfg.task.action_max)
    steps = int(round(seconds * cfg.task.policy_hz))
    pad_of = jnp.asarray(env.assigned_pad)

    def record(state):
        def one(ts, tick, metrics):
            s = team.sensors(ts.data)
            q = team.leader_quat(ts.data)
            return dict(pos=s.pos, vel=s.vel, pad=team.pad_pos(ts.data)[pad_of],
                        target=env.landing_points(ts.data, env.hover_at(tick)), hover=env.hover_at(tick),
                        crash=metrics["crash"] > 0, blowup=metrics["blowup"] > 0, leader_quat=q,
                        leader_tilt=quat_tilt(q), leg_x=ts.level.x, qpos=ts.data.qpos)
        return jax.vmap(one)(state.pipeline_state, state.info["tick"], state.metrics)

    @jax.jit
    def rollout(keys):
        state = worlds.reset(keys)

        def body(state, _):
            state = worlds.step(state, act(state.obs["state"]))
            return state, record(state)

        _, rec = jax.lax.scan(body, state, None, length=steps)
        first = record(state)
        return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b], axis=0), first, rec)

    rec = jax.device_get(rollout(jax.random.split(k_reset, trials)))
    rec = {k: np.swapaxes(np.asarray(v), 0, 1) for k, v in rec.items()}  # [T, W, ...] -> [W, T, ...]
    return Trajectories(**rec, terrain_ids=ids, dt=env.policy_dt, rest_z=env.rest_z, pad_half=env.pad_half,
                        land_height=cfg.task.land_height, land_speed=cfg.task.land_speed)
