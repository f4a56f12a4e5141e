"""PPO networks for a team of followers that share one policy.

The policy is a 9 -> 3 MLP applied to each follower's own Delta s: brax sees obs['state']
[batch, F * 9] and a distribution over [batch, F * 3]; this factory folds the followers into the
batch, so the same weights act on every follower and the exported network serves any F.
The observation normaliser brax keeps per element is pooled over followers before use (one
mean and std per Delta s component), so that the shared policy also shares its input scaling.
The critic sees obs['privileged_state'] with brax's standard value MLP.
"""
from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
from brax.training import distribution, networks, types
from brax.training.agents.ppo.networks import PPONetworks
from flax import linen

OBS_PER_FOLLOWER = 9
ACT_PER_FOLLOWER = 3


def pool_stats(mean, std, n_followers: int):
    """Per-element statistics [F * 9] -> one mean and std [9] pooled over followers:
    mean_k = mean_f m_fk, var_k = mean_f (s_fk^2 + (m_fk - mean_k)^2). numpy or jnp arrays."""
    mean = mean.reshape(n_followers, OBS_PER_FOLLOWER)
    std = std.reshape(n_followers, OBS_PER_FOLLOWER)
    m = mean.mean(axis=0)
    return m, ((std ** 2 + (mean - m) ** 2).mean(axis=0)) ** 0.5


def pooled_normalizer(params, n_followers: int):
    """brax running statistics for obs['state'] [F * 9] -> the same with the followers pooled
    (`pool_stats`), tiled back to [F * 9]."""
    sel = networks.normalizer_select(params, "state")
    m, s = pool_stats(sel.mean, sel.std, n_followers)
    return sel.replace(mean=jnp.tile(m, n_followers), std=jnp.tile(s, n_followers))


def make_team_networks(n_followers: int, policy_hidden: Sequence[int] = (64, 64),
                       value_hidden: Sequence[int] = (256, 256), activation=linen.swish, noise_scale: float = 1.0,
                       init_scale: float = 1.0):
    """A brax `network_factory` for the shared follower policy and a privileged critic.
    noise_scale multiplies the policy's action std (brax's `var_scale`; its initial std before
    the tanh is about 0.69 x noise_scale). init_scale multiplies the policy's output layer at
    initialisation: near 0, the untrained policy's mean set-point is near 0 (hover where it is)
    and its std the same for every input."""

    def factory(observation_size, action_size: int,
                preprocess_observations_fn: types.PreprocessObservationFn = types.identity_observation_preprocessor
                ) -> PPONetworks:
        F = n_followers
        if action_size != F * ACT_PER_FOLLOWER or observation_size["state"][-1] != F * OBS_PER_FOLLOWER:
            raise ValueError(f"team networks for {F} followers need obs 'state' {F * OBS_PER_FOLLOWER} and "
                             f"{F * ACT_PER_FOLLOWER} actions, got {observation_size['state']} and {action_size}")
        dist = distribution.NormalTanhDistribution(event_size=action_size, var_scale=noise_scale)
        mlp = networks.MLP(layer_sizes=list(policy_hidden) + [2 * ACT_PER_FOLLOWER], activation=activation,
                           kernel_init=jax.nn.initializers.lecun_uniform())

        def apply(processor_params, policy_params, obs):
            x = preprocess_observations_fn(obs["state"], pooled_normalizer(processor_params, F))
            x = x.reshape(x.shape[:-1] + (F, OBS_PER_FOLLOWER))
            out = mlp.apply(policy_params, x)  # [..., F, 6]: loc 3, scale 3 per follower
            loc = out[..., :ACT_PER_FOLLOWER].reshape(x.shape[:-2] + (-1,))
            scale = out[..., ACT_PER_FOLLOWER:].reshape(x.shape[:-2] + (-1,))
            return jnp.concatenate([loc, scale], axis=-1)  # brax's layout: all locs, then all scales

        def init(key):
            params = mlp.init(key, jnp.zeros((1, OBS_PER_FOLLOWER)))
            last = f"hidden_{len(policy_hidden)}"
            out = params["params"][last]
            return {**params, "params": {**params["params"], last: {**out, "kernel": init_scale * out["kernel"]}}}

        policy = networks.FeedForwardNetwork(init=init, apply=apply)
        value = networks.make_value_network(observation_size, preprocess_observations_fn=preprocess_observations_fn,
                                            hidden_layer_sizes=value_hidden, activation=activation,
                                            obs_key="privileged_state")
        return PPONetworks(policy_network=policy, value_network=value, parametric_action_distribution=dist)

    return factory
