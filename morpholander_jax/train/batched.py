"""PPO for K members at once: one jitted program, vmapped over members (as purejaxrl over seeds).

A member is a TrainConfig. Members trained together share everything that shapes the program
(environment structure, world and batch counts, networks, curriculum plan) and may differ in the
BATCHED keys: PPO's numeric hyperparameters, the reward weights and the seed. Each member has its
own worlds (terrains, masses and lags from its seed), networks, normaliser and optimizer, and
nothing is reduced across members, so a member trains the same batched as alone (tested).

The training step is brax's own (brax/training/agents/ppo/train.py), built from its parts:
`acting.generate_unroll`, `running_statistics.update`, `ppo.losses.compute_ppo_loss` and adam
after global-norm clipping, with the hyperparameters as traced per-member values where brax has
Python constants. The learning rate scales adam's step directly, so the optimizer state keeps
brax's layout and a member's TrainingState exports like any run's.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect

import jax
import jax.numpy as jnp
import optax
from brax.training import acting, types
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from flax import struct

from morpholander_jax.config import get_path
from morpholander_jax.envs.rewards import WEIGHTS
from morpholander_jax.envs.wrappers import randomization_fn, wrap_for_training
from morpholander_jax.train import compat
from morpholander_jax.train.config import BATCHED_PPO_KEYS, TrainConfig
from morpholander_jax.train.networks import make_team_networks
from morpholander_jax.train.run import Stage, plan, stage_env

compat.install()
from brax.training.agents.ppo import train as ppo_train  # noqa: E402  (after the jax compatibility shim)

TrainingState = ppo_train.TrainingState

PPO_KEYS = BATCHED_PPO_KEYS

# brax.ppo.train's defaults for the arguments run.py leaves to brax, so both trainers agree.
_BRAX = {k: v.default for k, v in inspect.signature(ppo_train.train).parameters.items()}
EPISODE_KEYS = ("sum_reward", "length", "landing_error_cm", "success", "crash", "landed_fraction")


@struct.dataclass
class Hyper:
    """One member's batched values ([] each; [K] when stacked)."""
    seed: jax.Array
    ppo: dict  # PPO_KEYS -> []
    reward: dict  # WEIGHTS -> []


def hyper_of(cfgs: list[TrainConfig]) -> Hyper:
    """The members' batched values stacked along a leading axis [K]."""
    return Hyper(seed=jnp.array([c.seed for c in cfgs], jnp.int32),
                 ppo={k: jnp.array([getattr(c.ppo, k) for c in cfgs], jnp.float32) for k in PPO_KEYS},
                 reward={w: jnp.array([getattr(c.env.reward, w) for c in cfgs], jnp.float32) for w in WEIGHTS})


def structure(cfg: TrainConfig) -> TrainConfig:
    """`cfg` with every batched key at its default: members with equal structure batch together."""
    base = TrainConfig()
    out = dataclasses.replace(cfg, seed=base.seed)
    out = dataclasses.replace(out, ppo=dataclasses.replace(out.ppo, **{k: getattr(base.ppo, k) for k in PPO_KEYS}))
    reward = dataclasses.replace(out.env.reward, **{w: get_path(base, f"env.reward.{w}") for w in WEIGHTS})
    return dataclasses.replace(out, env=dataclasses.replace(out.env, reward=reward))


def _optimizer(max_grad_norm) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.scale_by_adam())


def _member_keys(seed):
    """(policy, value, worlds, training) keys of a member, from its seed alone."""
    return jax.random.split(jax.random.PRNGKey(seed), 4)


def _episode_stats(data: types.Transition) -> dict:
    """Sums over the finished episodes in `data` (means are taken per epoch): 'episodes' and each
    EPISODE_KEYS metric at the episode's end."""
    done = data.extras["state_extras"]["episode_done"]
    m = data.extras["state_extras"]["episode_metrics"]
    out = {"episodes": jnp.sum(done)}
    out.update({k: jnp.sum(m[k] * done) for k in EPISODE_KEYS})
    return out


class BatchedPPO:
    """Train members sharing `structure(cfg)` for `cfg`'s curriculum plan.

    `init(hyper)` -> carry; `run_stage(carry, hyper, stage_index, on_epoch)` trains one stage;
    carry = (TrainingState, env state, key), every leaf with a leading member axis [K, ...].
    """

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.stages: list[Stage] = plan(cfg)
        p = cfg.ppo
        self.unrolls = p.batch_size * p.num_minibatches // p.num_envs  # unrolls per training step
        self.steps_per_training_step = p.env_steps_per_training_step
        env0 = stage_env(cfg, self.stages[0])
        self.n_followers = env0.n_followers
        normalize = running_statistics.normalize if p.normalize_observations else types.identity_observation_preprocessor
        self.network = make_team_networks(env0.n_followers, p.policy_hidden, p.value_hidden,
                                          noise_scale=p.noise_scale)(
            env0.observation_size, env0.action_size, preprocess_observations_fn=normalize)
        self.make_policy = ppo_networks.make_inference_fn(self.network)
        self._obs_specs = {k: specs.Array(v, jnp.dtype("float32")) for k, v in env0.observation_size.items()}
        self._envs = [stage_env(cfg, s) for s in self.stages]
        self._init = jax.jit(jax.vmap(self._init_one))
        self._starts = [jax.jit(jax.vmap(functools.partial(self._start_one, i))) for i in range(len(self.stages))]
        self._epochs = [jax.jit(jax.vmap(functools.partial(self._epoch_one, i)), donate_argnums=(0,))
                        for i in range(len(self.stages))]

    # --- one member ------------------------------------------------------------------------
    def _worlds(self, stage: int, hyper: Hyper):
        """The member's wrapped batch of num_envs worlds for `stage` (its terrains for the run)."""
        env = self._envs[stage]
        _, _, k_worlds, _ = _member_keys(hyper.seed)
        rand = functools.partial(randomization_fn(env), rng=jax.random.split(k_worlds, self.cfg.ppo.num_envs))
        return wrap_for_training(env, self.cfg.env.episode_steps, 1, randomization_fn=rand,
                                 reward_weights=hyper.reward)

    def _init_one(self, hyper: Hyper) -> TrainingState:
        k_policy, k_value, _, _ = _member_keys(hyper.seed)
        params = ppo_losses.PPONetworkParams(policy=self.network.policy_network.init(k_policy),
                                             value=self.network.value_network.init(k_value))
        return TrainingState(optimizer_state=_optimizer(hyper.ppo["max_grad_norm"]).init(params), params=params,
                             normalizer_params=running_statistics.init_state(
                                 self._obs_specs, std_eps=_BRAX["normalize_observations_std_eps"]),
                             env_steps=types.UInt64(hi=jnp.zeros((), jnp.uint32), lo=jnp.zeros((), jnp.uint32)))

    def _start_one(self, stage: int, ts: TrainingState, hyper: Hyper):
        """Fresh worlds for `stage` (as each stage's ppo.train call resets them)."""
        _, _, k_worlds, k_train = _member_keys(hyper.seed)
        keys = jax.random.split(jax.random.fold_in(k_worlds, 1 + stage), self.cfg.ppo.num_envs)
        return ts, self._worlds(stage, hyper).reset(keys), jax.random.fold_in(k_train, stage)

    def _epoch_one(self, stage: int, carry, hyper: Hyper):
        p, h = self.cfg.ppo, hyper.ppo
        env = self._worlds(stage, hyper)
        optimizer = _optimizer(h["max_grad_norm"])
        loss_fn = functools.partial(
            ppo_losses.compute_ppo_loss, ppo_network=self.network, entropy_cost=h["entropy_cost"],
            discounting=h["discounting"], reward_scaling=h["reward_scaling"], gae_lambda=h["gae_lambda"],
            clipping_epsilon=h["clipping_epsilon"], normalize_advantage=_BRAX["normalize_advantage"],
            vf_coefficient=_BRAX["vf_loss_coefficient"])
        grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

        def minibatch(c, data, normalizer):
            opt_state, params, key = c
            key, key_loss = jax.random.split(key)
            (_, metrics), grads = grad_fn(params, normalizer, data, key_loss)
            updates, opt_state = optimizer.update(grads, opt_state)
            params = optax.apply_updates(params, jax.tree.map(lambda u: -h["learning_rate"] * u, updates))
            return (opt_state, params, key), metrics

        def sgd(c, _, data, normalizer):
            opt_state, params, key = c
            key, key_perm, key_grad = jax.random.split(key, 3)
            shuffled = jax.tree.map(lambda x: jax.random.permutation(key_perm, x).reshape(
                (p.num_minibatches, -1) + x.shape[1:]), data)
            (opt_state, params, _), metrics = jax.lax.scan(
                functools.partial(minibatch, normalizer=normalizer), (opt_state, params, key_grad), shuffled)
            return (opt_state, params, key), metrics

        def training_step(c, _):
            ts, state, key = c
            key_sgd, key_unroll, key = jax.random.split(key, 3)
            policy = self.make_policy((ts.normalizer_params, ts.params.policy, ts.params.value))

            def unroll(uc, _):
                s, k = uc
                k, k_next = jax.random.split(k)
                s, data = acting.generate_unroll(env, s, policy, k, p.unroll_length,
                                                 extra_fields=("truncation", "episode_metrics", "episode_done"))
                return (s, k_next), data

            (state, _), data = jax.lax.scan(unroll, (state, key_unroll), None, length=self.unrolls)
            # [unrolls, unroll_length, envs, ...] -> [unrolls * envs, unroll_length, ...], as brax
            data = jax.tree.map(lambda x: jnp.swapaxes(x, 1, 2), data)
            data = jax.tree.map(lambda x: jnp.reshape(x, (-1,) + x.shape[2:]), data)
            normalizer = running_statistics.update(ts.normalizer_params, data.observation)
            (opt_state, params, _), metrics = jax.lax.scan(
                functools.partial(sgd, data=data, normalizer=normalizer),
                (ts.optimizer_state, ts.params, key_sgd), None, length=p.num_updates_per_batch)
            ts = TrainingState(optimizer_state=opt_state, params=params, normalizer_params=normalizer,
                               env_steps=ts.env_steps + self.steps_per_training_step)
            metrics = jax.tree.map(jnp.mean, metrics)
            metrics.update(_episode_stats(data))
            return (ts, state, key), metrics

        carry, metrics = jax.lax.scan(training_step, carry, None, length=self.stages[stage].steps_per_epoch)
        n = jnp.sum(metrics["episodes"])
        out = {f"loss/{k}": jnp.mean(v) for k, v in metrics.items() if k != "episodes" and k not in EPISODE_KEYS}
        out.update({f"episode/{k}": jnp.sum(metrics[k]) / jnp.maximum(n, 1) for k in EPISODE_KEYS})
        out["episodes"] = n
        return carry, out

    # --- all members -----------------------------------------------------------------------
    def init(self, hyper: Hyper) -> TrainingState:
        return self._init(hyper)

    def start_stage(self, stage: int, ts: TrainingState, hyper: Hyper):
        return self._starts[stage](ts, hyper)

    def epoch(self, stage: int, carry, hyper: Hyper):
        """One epoch (steps_per_epoch training steps) of every member -> (carry, metrics [K])."""
        return self._epochs[stage](carry, hyper)

    def train(self, hyper: Hyper, on_epoch=lambda stage, epoch, metrics: None) -> TrainingState:
        """The whole plan for every member; `on_epoch(stage, epoch, metrics [K])` after each epoch."""
        ts = self.init(hyper)
        for si, stage in enumerate(self.stages):
            carry = self.start_stage(si, ts, hyper)
            for e in range(stage.epochs):
                carry, metrics = self.epoch(si, carry, hyper)
                on_epoch(si, e, jax.device_get(metrics))
            ts = carry[0]
        return ts
