"""PPO for K members at once from brax's public parts, the world axis sharded over devices.

A member is a TrainConfig. Members trained together share everything that shapes the program
(environment structure, world and batch counts, networks, plan) and may differ in the BATCHED
keys (`Hyper`): PPO's numeric hyperparameters, the reward weights, the start curriculum (stage
boundary, air starts, start distance, hold radius: train/curriculum.py) and the seed. `train`
is K = 1. Each member has its own worlds (terrains, masses and lags from its seed), networks,
normaliser and optimizer; nothing is reduced across members, so a member trains the same batched
as alone.

Programs (each compiled once per member count, ahead of time, so a later call with other input
layouts fails instead of recompiling; every curriculum stage runs in the same programs):
  init(hyper) -> TrainState [K]
  start(stage, train, hyper) -> Carry [K]: fresh worlds
  epoch(stage, carry, hyper) -> (Carry, metrics [K]): `steps_per_epoch` PPO training steps,
      each `unrolls` x (a new pool of fresh starts, of the step's curriculum, then
      `generate_unroll` of unroll_length steps), the normaliser update,
      num_updates_per_batch passes of num_minibatches minibatches (GAE inside brax's
      `compute_ppo_loss`), clipped adam, then the policy's moving average (ppo.policy_ema);
      the carry is donated
  evaluate(stage, train, hyper) -> per-world episode sums [K, num_eval_envs]: one episode of
      the deterministic averaged policy on the member's evaluation worlds (the same worlds and keys at
      every evaluation; the starts are the learner's curriculum stage's, never in the air)
Inside `jax.shard_map` over the mesh axis WORLDS every device steps its slice of the worlds;
gradients and the normaliser's statistics are averaged over the axis, so parameters stay
replicated. Per-world random draws (terrains, resets) come from the world's global index and do
not depend on the device count; action noise and minibatch order are drawn per device.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
from typing import Any

import jax
import jax.numpy as jnp
import optax
from brax.envs.wrappers.training import DomainRandomizationVmapWrapper, EpisodeWrapper, EvalWrapper
from brax.training import acting, types
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from morpholander_jax.config import get_path, set_path
from morpholander_jax.envs import LandingEnv
from morpholander_jax.envs.rewards import WEIGHTS
from morpholander_jax.envs.episode_end import CRASH_CAUSES
from morpholander_jax.envs.randomization import randomization_fn
from morpholander_jax.envs.wrappers import wrap_for_training
from morpholander_jax.train import curriculum
from morpholander_jax.train.config import ADAPTIVE_LR_BOUNDS, BATCHED_CURRICULUM_KEYS, BATCHED_PPO_KEYS, TrainConfig
from morpholander_jax.train.devices import WORLDS, laid_out, mesh, replicated
from morpholander_jax.train.networks import make_team_networks
from morpholander_jax.train.plan import Stage, plan

PPO_KEYS = BATCHED_PPO_KEYS
EPISODE_KEYS = ("sum_reward", "length", "landing_error_cm", "success", "crash", "landed_fraction") + tuple(
    f"crash/{c}" for c in CRASH_CAUSES)
EXTRA_FIELDS = ("truncation", "episode_metrics", "episode_done")
# brax ppo.train's defaults for the loss options this trainer does not expose
NORMALIZE_ADVANTAGE = True
VF_COEFFICIENT = 0.5


@struct.dataclass
class Hyper:
    """One member's batched values ([] each; [K] when stacked)."""
    seed: jax.Array
    ppo: dict  # PPO_KEYS -> []
    reward: dict  # WEIGHTS -> []
    curriculum: dict  # curriculum.KEYS -> []


@struct.dataclass
class TrainState:
    """The learner: saved as a checkpoint's `state` (export reads policy_average and normaliser)."""
    optimizer_state: Any
    params: ppo_losses.PPONetworkParams
    # the policy that is evaluated, checkpointed as best and exported: the exponential moving
    # average of params.policy over training steps (ppo.policy_ema; at 0 it is params.policy)
    policy_average: Any
    normalizer_params: running_statistics.RunningStatisticsState
    env_steps: types.UInt64
    learning_rate: jax.Array  # [] the next update's (ppo.learning_rate_schedule)


@struct.dataclass
class Carry:
    """What one epoch hands to the next: the learner, the worlds [.., W, ...] and the key."""
    train: TrainState
    env: Any  # brax State of the wrapped worlds
    key: jax.Array


def hyper_of(cfgs: list[TrainConfig]) -> Hyper:
    """The members' batched values stacked along a leading axis [K]."""
    return Hyper(seed=jnp.array([c.seed for c in cfgs], jnp.int32),
                 ppo={k: jnp.array([getattr(c.ppo, k) for c in cfgs], jnp.float32) for k in PPO_KEYS},
                 reward={w: jnp.array([getattr(c.env.reward, w) for c in cfgs], jnp.float32) for w in WEIGHTS},
                 curriculum={k: jnp.array([curriculum.values(c)[k] for c in cfgs], jnp.float32)
                             for k in curriculum.KEYS})


def structure(cfg: TrainConfig) -> TrainConfig:
    """`cfg` with every batched key at its default: members with equal structure batch together."""
    base = TrainConfig()
    out = dataclasses.replace(cfg, seed=base.seed)
    out = dataclasses.replace(out, ppo=dataclasses.replace(out.ppo, **{k: getattr(base.ppo, k) for k in PPO_KEYS}))
    reward = dataclasses.replace(out.env.reward, **{w: get_path(base, f"env.reward.{w}") for w in WEIGHTS})
    out = dataclasses.replace(out, env=dataclasses.replace(out.env, reward=reward))
    for key in BATCHED_CURRICULUM_KEYS:
        out = set_path(out, key, repr(get_path(base, key)))
    return out


def env_steps(ts) -> int:
    """A (host) TrainState's UInt64 step counter as an int."""
    return (int(ts.env_steps.hi) << 32) + int(ts.env_steps.lo)


@struct.dataclass
class _Keys:
    policy: jax.Array
    value: jax.Array
    worlds: jax.Array  # training worlds: randomization, then resets per stage
    train: jax.Array
    eval: jax.Array  # evaluation worlds and their starts


def _keys(seed) -> _Keys:
    """A member's keys, from its seed alone."""
    return _Keys(*jax.random.split(jax.random.PRNGKey(seed), 5))


def _optimizer(max_grad_norm) -> optax.GradientTransformation:
    """brax's clip-then-adam; the learning rate scales the update in `_epoch_one` (it is traced)."""
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.scale_by_adam())


def adaptive_kl(lr: jax.Array, kl: jax.Array, desired_kl: jax.Array) -> jax.Array:
    """brax's ADAPTIVE_KL rule (rsl_rl's): the learning rate / 1.5 when the mean KL of the
    updated policy from the data's exceeds 2 x desired_kl, x 1.5 when it is below half of it."""
    lo, hi = ADAPTIVE_LR_BOUNDS
    lr = jnp.where(kl > 2.0 * desired_kl, jnp.maximum(lo, lr / 1.5), lr)
    return jnp.where((kl < desired_kl / 2.0) & (kl > 0.0), jnp.minimum(hi, lr * 1.5), lr)


def _steps(env_steps: types.UInt64) -> jax.Array:
    """[] float32 of a UInt64 step counter."""
    return env_steps.hi.astype(jnp.float32) * 2.0 ** 32 + env_steps.lo.astype(jnp.float32)


def linear_decay(lr0: jax.Array, env_steps: types.UInt64, num_timesteps: int) -> jax.Array:
    """lr0 falling linearly to 0 at num_timesteps env steps."""
    return lr0 * jnp.clip(1.0 - _steps(env_steps) / float(num_timesteps), 0.0, 1.0)


def moving_average(average, params, decay: jax.Array, updates: jax.Array):
    """The average after `updates` earlier ones, leaf by leaf: d * average + (1 - d) * params with
    d = min(decay, updates / (updates + 1)), so that the first 1 / (1 - decay) updates are averaged
    alike and the untrained weights drop out at the first (decay 0: params exactly)."""
    d = jnp.minimum(decay, updates / (updates + 1.0))
    return jax.tree.map(lambda a, x: d * a + (1.0 - d) * x, average, params)


def _episode_sums(data: types.Transition) -> dict:
    """Sums over the episodes that ended in `data`: 'episodes' and each EPISODE_KEYS metric."""
    done = data.extras["state_extras"]["episode_done"]
    m = data.extras["state_extras"]["episode_metrics"]
    out = {"episodes": jnp.sum(done)}
    out.update({f"episode/{k}": jnp.sum(m[k] * done) for k in EPISODE_KEYS})
    return out


class Trainer:
    """The programs for members sharing `structure(cfg)`, over `cfg`'s devices and plan."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.stages: list[Stage] = plan(cfg)
        p = cfg.ppo
        self.mesh = mesh(cfg)
        self.devices = self.mesh.size
        self.unrolls = p.batch_size * p.num_minibatches // p.num_envs  # unrolls per training step
        self.env_steps_per_training_step = p.env_steps_per_training_step
        # one env for every stage and curriculum: the member's values come in `with_curriculum`
        self._env = env0 = LandingEnv(cfg.env)
        normalize = running_statistics.normalize if p.normalize_observations else types.identity_observation_preprocessor
        self.network = make_team_networks(env0.n_followers, p.policy_hidden, p.value_hidden,
                                          noise_scale=p.noise_scale, init_scale=p.policy_init_scale,
                                          mirror=p.policy_mirror, anchor=p.policy_anchor,
                                          turns=p.policy_turns, symmetry_weight=p.policy_symmetry_weight,
                                          zoom=p.policy_zoom)(
            env0.observation_size, env0.action_size, preprocess_observations_fn=normalize)
        self.make_policy = ppo_networks.make_inference_fn(self.network)
        self._obs_specs = {k: specs.Array(v, jnp.dtype("float32")) for k, v in env0.observation_size.items()}
        self._compiled: dict = {}
        self.compile_s: dict = {}  # (program, stage, K) -> seconds spent compiling it
        self.phase = lambda text: contextlib.nullcontext()  # shows what compiles (train/progress.py)

    # --- one member on one device's worlds ---------------------------------------------------
    def _local(self, keys: jax.Array) -> jax.Array:
        """This device's slice [W / D, 2] of per-world keys [W, 2]."""
        n = keys.shape[0] // self.devices
        return jax.lax.dynamic_slice_in_dim(keys, jax.lax.axis_index(WORLDS) * n, n)

    def _randomization(self, stage: int, world_keys: jax.Array):
        """brax's randomization_fn for this device's slice of the worlds of `world_keys` [W, 2].
        Every world is drawn and the slice kept, so that what a world gets (its terrain, masses,
        lags, and in `mix` whether it is rough) depends on its global index only."""
        rand = randomization_fn(self._env)
        n = world_keys.shape[0] // self.devices
        offset = jax.lax.axis_index(WORLDS) * n

        def local(model):
            batched, axes = rand(model, world_keys)
            mine = jax.tree.map(lambda a, x: x if a is None else jax.lax.dynamic_slice_in_dim(x, offset, n, axis=a),
                                axes, batched, is_leaf=lambda a: a is None)
            return mine, axes

        return local

    def _worlds(self, stage: int, hyper: Hyper):
        """(models, in_axes) of the member's training worlds on this device (randomized)."""
        rand = self._randomization(stage, jax.random.split(_keys(hyper.seed).worlds, self.cfg.ppo.num_envs))
        return rand(self._env.sys)

    def _train_env(self, hyper: Hyper, env_steps: types.UInt64, worlds):
        """The member's training worlds (`_worlds`) on this device, auto-resetting
        (envs/wrappers.py), their fresh starts of the curriculum of a training step starting at
        `env_steps`."""
        now = curriculum.now(hyper.curriculum, _steps(env_steps))
        env = self._env.with_reward_weights(hyper.reward).with_curriculum(now)
        return wrap_for_training(env, self.cfg.env.episode_steps, 1, randomization_fn=lambda model: worlds)

    def _eval_env(self, stage: int, hyper: Hyper, world_keys: jax.Array, env_steps: types.UInt64):
        """The member's evaluation worlds on this device, with brax's episode sums and no
        auto-reset: one episode is evaluated, and a reset inside the step would only add to the
        program that XLA compiles. Starts: the learner's stage's, never in the air."""
        now = curriculum.evaluated(hyper.curriculum, _steps(env_steps), self.env_steps_per_training_step)
        env = self._env.with_reward_weights(hyper.reward).with_curriculum(now)
        batched = DomainRandomizationVmapWrapper(env, self._randomization(stage, world_keys))
        episodes = EpisodeWrapper(batched, self.cfg.env.episode_steps, 1)
        return EvalWrapper(episodes)

    def _init_one(self, hyper: Hyper) -> TrainState:
        k = _keys(hyper.seed)
        params = ppo_losses.PPONetworkParams(policy=self.network.policy_network.init(k.policy),
                                             value=self.network.value_network.init(k.value))
        return TrainState(optimizer_state=_optimizer(hyper.ppo["max_grad_norm"]).init(params), params=params,
                          policy_average=params.policy,
                          normalizer_params=running_statistics.init_state(self._obs_specs, std_eps=jnp.float32(0.0)),
                          env_steps=types.UInt64(hi=jnp.zeros((), jnp.uint32), lo=jnp.zeros((), jnp.uint32)),
                          learning_rate=hyper.ppo["learning_rate"])

    def _start_one(self, stage: int, ts: TrainState, hyper: Hyper) -> Carry:
        k = _keys(hyper.seed)
        resets = jax.random.split(jax.random.fold_in(k.worlds, 1 + stage), self.cfg.ppo.num_envs)
        state = self._train_env(hyper, ts.env_steps, self._worlds(stage, hyper)).reset(self._local(resets))
        return Carry(train=ts, env=state, key=jax.random.fold_in(k.train, stage))

    def _epoch_one(self, stage: int, carry: Carry, hyper: Hyper):
        p, h = self.cfg.ppo, hyper.ppo
        worlds = self._worlds(stage, hyper)  # once: only the curriculum changes between training steps
        device = jax.lax.axis_index(WORLDS)
        optimizer = _optimizer(h["max_grad_norm"])
        loss_fn = functools.partial(
            ppo_losses.compute_ppo_loss, ppo_network=self.network, entropy_cost=h["entropy_cost"],
            discounting=h["discounting"], reward_scaling=h["reward_scaling"], gae_lambda=h["gae_lambda"],
            clipping_epsilon=h["clipping_epsilon"], normalize_advantage=NORMALIZE_ADVANTAGE,
            vf_coefficient=VF_COEFFICIENT)
        grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

        def minibatch(c, data, normalizer):
            opt_state, params, lr, key = c
            key, key_loss = jax.random.split(key)
            (_, metrics), grads = grad_fn(params, normalizer, data, key_loss)
            grads = jax.lax.pmean(grads, WORLDS)  # data-parallel: every device applies the same update
            if p.learning_rate_schedule == "adaptive_kl":  # as brax: this minibatch's KL sets its step
                lr = adaptive_kl(lr, jax.lax.pmean(metrics["kl_mean"], WORLDS), h["desired_kl"])
            metrics["learning_rate"] = lr
            updates, opt_state = optimizer.update(grads, opt_state)
            params = optax.apply_updates(params, jax.tree.map(lambda u: -lr * u, updates))
            return (opt_state, params, lr, key), metrics

        def sgd(c, _, data, normalizer):
            opt_state, params, lr, key = c
            key, key_perm, key_grad = jax.random.split(key, 3)
            shuffled = jax.tree.map(lambda x: jax.random.permutation(key_perm, x).reshape(
                (p.num_minibatches, -1) + x.shape[1:]), data)
            (opt_state, params, lr, _), metrics = jax.lax.scan(
                functools.partial(minibatch, normalizer=normalizer), (opt_state, params, lr, key_grad), shuffled)
            return (opt_state, params, lr, key), metrics

        def training_step(c: Carry, _):
            ts = c.train
            env = self._train_env(hyper, ts.env_steps, worlds)  # this step's curriculum
            key_sgd, key_unroll, key = jax.random.split(c.key, 3)
            key_sgd, key_unroll = jax.random.fold_in(key_sgd, device), jax.random.fold_in(key_unroll, device)
            policy = self.make_policy((ts.normalizer_params, ts.params.policy, ts.params.value))

            def unroll(uc, _):
                s, k = uc
                k, k_next = jax.random.split(k)
                s = env.refresh(s)  # this unroll's fresh starts for the worlds that finish (envs/wrappers.py)
                s, data = acting.generate_unroll(env, s, policy, k, p.unroll_length, extra_fields=EXTRA_FIELDS)
                return (s, k_next), data

            (state, _), data = jax.lax.scan(unroll, (c.env, key_unroll), None, length=self.unrolls)
            # [unrolls, unroll_length, worlds, ...] -> [unrolls * worlds, unroll_length, ...], as brax
            data = jax.tree.map(lambda x: jnp.swapaxes(x, 1, 2), data)
            data = jax.tree.map(lambda x: jnp.reshape(x, (-1,) + x.shape[2:]), data)
            normalizer = running_statistics.update(ts.normalizer_params, data.observation, pmap_axis_name=WORLDS)
            lr = ts.learning_rate
            if p.learning_rate_schedule == "linear":
                lr = linear_decay(h["learning_rate"], ts.env_steps, p.num_timesteps)
            (opt_state, params, lr, _), metrics = jax.lax.scan(
                functools.partial(sgd, data=data, normalizer=normalizer),
                (ts.optimizer_state, ts.params, lr, key_sgd), None, length=p.num_updates_per_batch)
            ts = TrainState(optimizer_state=opt_state, params=params, normalizer_params=normalizer,
                            policy_average=moving_average(ts.policy_average, params.policy, h["policy_ema"],
                                                           _steps(ts.env_steps) / self.env_steps_per_training_step),
                            env_steps=ts.env_steps + self.env_steps_per_training_step, learning_rate=lr)
            metrics = jax.tree.map(jnp.mean, metrics)
            metrics.update(_episode_sums(data))
            return Carry(train=ts, env=state, key=key), metrics

        carry, metrics = jax.lax.scan(training_step, carry, None, length=self.stages[stage].steps_per_epoch)
        sums = {k: jax.lax.psum(jnp.sum(metrics.pop(k)), WORLDS) for k in list(metrics)
                if k == "episodes" or k.startswith("episode/")}
        out = {f"training/{k}": jax.lax.pmean(jnp.mean(v), WORLDS) for k, v in metrics.items()}
        return carry, {**out, **sums}

    def _evaluate_one(self, stage: int, ts: TrainState, hyper: Hyper) -> dict:
        p = self.cfg.ppo
        k_worlds, k_starts = jax.random.split(_keys(hyper.seed).eval)
        env = self._eval_env(stage, hyper, jax.random.split(k_worlds, p.num_eval_envs), ts.env_steps)
        state = env.reset(self._local(jax.random.split(k_starts, p.num_eval_envs)))
        policy = self.make_policy((ts.normalizer_params, ts.policy_average, ts.params.value),
                                  deterministic=p.deterministic_eval)

        def step(s, key):
            return env.step(s, policy(s.obs, key)[0]), None

        keys = jax.random.split(jax.random.fold_in(k_starts, jax.lax.axis_index(WORLDS)), self.cfg.env.episode_steps)
        state, _ = jax.lax.scan(step, state, keys)
        m = state.info["eval_metrics"]
        return {**m.episode_metrics, "episode_steps": m.episode_steps}

    # --- programs over all members and devices ----------------------------------------------
    def _sharded(self, fn, in_specs, out_specs):
        # check_vma off: MJX's solver loops mix per-device and replicated values, which jax's
        # static replication check rejects; replication holds by construction (pmean'd updates)
        return jax.shard_map(jax.vmap(fn), mesh=self.mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)

    def _program(self, name: str, stage: int, fn, args: tuple, donate: tuple = (), out_shardings=None):
        """The compiled program of `fn` for these arguments' shapes and layouts, compiled ahead of
        time on first use per (name, stage, K) inside `self.phase`."""
        key = (name, stage, jax.tree.leaves(args[-1])[0].shape[0])
        if key not in self._compiled:
            with self.phase(f"compiling {PROGRAM_NAMES[name]}"):
                t0 = time.perf_counter()
                jitted = jax.jit(fn, donate_argnums=donate, out_shardings=out_shardings)
                self._compiled[key] = jitted.lower(*args).compile()
                self.compile_s[key] = time.perf_counter() - t0
        return self._compiled[key]

    def put_hyper(self, hyper: Hyper) -> Hyper:
        """`hyper` replicated on the mesh (the layout every program takes)."""
        return jax.device_put(hyper, replicated(self.mesh))

    def init(self, hyper: Hyper) -> TrainState:
        fn = jax.vmap(self._init_one)
        return self._program("init", 0, fn, (hyper,), out_shardings=replicated(self.mesh))(hyper)

    def start(self, stage: int, ts: TrainState, hyper: Hyper) -> Carry:
        fn = self._sharded(functools.partial(self._start_one, stage), (P(), P()), CARRY_SPEC)
        carry = self._program("start", stage, fn, (ts, hyper))(ts, hyper)
        # On one device jax hands every output back replicated; laid out as CARRY_SPEC names, a
        # fresh carry is the same program input as a restored one (train/run.py), layout included.
        return jax.tree.map(lambda spec, part: laid_out(part, NamedSharding(self.mesh, spec)), CARRY_SPEC, carry,
                            is_leaf=lambda x: isinstance(x, P))

    def _epoch_program(self, stage: int, carry: Carry, hyper: Hyper):
        fn = self._sharded(functools.partial(self._epoch_one, stage), (CARRY_SPEC, P()), (CARRY_SPEC, P()))
        return self._program("epoch", stage, fn, (carry, hyper), donate=(0,))

    def _evaluate_program(self, stage: int, ts: TrainState, hyper: Hyper):
        fn = self._sharded(functools.partial(self._evaluate_one, stage), (P(), P()), P(None, WORLDS))
        return self._program("evaluate", stage, fn, (ts, hyper))

    def carry_shapes(self, stage: int, hyper: Hyper) -> Carry:
        """The shapes [K, ...] of `start(stage, ...)`'s carry, without running anything."""
        ts = jax.eval_shape(jax.vmap(self._init_one), hyper)
        fn = self._sharded(functools.partial(self._start_one, stage), (P(), P()), CARRY_SPEC)
        return jax.eval_shape(fn, ts, hyper)

    def prepare(self, stage: int, carry: Carry, hyper: Hyper, evaluate: bool = True) -> None:
        """Compile the stage's epoch (and evaluation) now, so that no epoch's time includes it."""
        self._epoch_program(stage, carry, hyper)
        if evaluate:
            self._evaluate_program(stage, carry.train, hyper)

    def epoch(self, stage: int, carry: Carry, hyper: Hyper):
        """One epoch of every member -> (carry, metrics [K]); `carry` is donated."""
        return self._epoch_program(stage, carry, hyper)(carry, hyper)

    def evaluate(self, stage: int, ts: TrainState, hyper: Hyper) -> dict:
        """Per-world episode sums of one evaluation episode -> name -> [K, num_eval_envs]."""
        return self._evaluate_program(stage, ts, hyper)(ts, hyper)


PROGRAM_NAMES = {"init": "the networks' initialisation", "start": "the worlds' reset",
                 "epoch": "the training epoch", "evaluate": "the evaluation rollout"}
# Carry leaves: members whole; the worlds' state [K, W, ...] split over the devices.
CARRY_SPEC = Carry(train=P(), env=P(None, WORLDS), key=P())
