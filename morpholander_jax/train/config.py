"""Training configuration: the environment, PPO's settings, the curriculum and the devices.

Experiments (morpholander_jax/experiments/*.py) define `CONFIG = TrainConfig(...)`; the CLI applies dotted
`--set` overrides and `validate` checks everything, the batch divisibility included, before
any environment is built.
"""
from __future__ import annotations

import dataclasses

from morpholander_jax.config import require
from morpholander_jax.envs.config import REWARD_WEIGHTS, EnvConfig

MIRROR_AXES = "xy"  # the horizontal axes a policy may be mirrored in (ppo.policy_mirror)
POLICY_TURNS = (1, 2, 4)  # ppo.policy_turns: the turns whose maps are exact (entries 0, +-1)


LR_SCHEDULES = ("constant", "linear", "adaptive_kl")
# brax's bounds for its adaptive KL learning rate (ppo.train's learning_rate_schedule_min/max_lr)
ADAPTIVE_LR_BOUNDS = (1e-5, 1e-2)


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO's settings (brax ppo.train's names) and the network sizes."""
    num_timesteps: int = 2_000_000
    num_envs: int = 64
    num_eval_envs: int = 16
    num_evals: int = 8  # evaluations (and checkpoints) over the whole run, the initial one included
    unroll_length: int = 20
    batch_size: int = 64
    num_minibatches: int = 4
    num_updates_per_batch: int = 4
    learning_rate: float = 3e-4  # the first step's; `learning_rate_schedule` says how it changes
    # constant | linear (to 0 at num_timesteps) | adaptive_kl (brax's ADAPTIVE_KL: after every
    # minibatch, /1.5 when the policy's KL from the data's exceeds 2 desired_kl, x1.5 below half,
    # within [1e-5, 1e-2])
    learning_rate_schedule: str = "constant"
    desired_kl: float = 0.01
    entropy_cost: float = 1e-3
    discounting: float = 0.97
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.2
    reward_scaling: float = 0.1
    max_grad_norm: float = 1.0
    normalize_observations: bool = True
    deterministic_eval: bool = True
    policy_hidden: tuple[int, ...] = (64, 64)
    value_hidden: tuple[int, ...] = (256, 256)
    noise_scale: float = 0.5  # multiplies the policy's action std (1: brax's, about 0.69 at the start)
    policy_init_scale: float = 0.01  # multiplies the policy's output layer at initialisation (near 0: mean set-point 0)
    # horizontal axes the policy is mirrored in ("" none, "x", "y", "xy"): its set-point flips with
    # Delta s along them exactly (train/networks.py)
    policy_mirror: str = ""
    # no horizontal set-point where the follower is horizontally on its target and still
    # (train/networks.py)
    policy_anchor: bool = False
    # the policy turns with Delta s about the vertical by every multiple of 360 / policy_turns
    # degrees (1: not at all, 2, 4), so that it treats every horizontal direction alike (train/networks.py)
    policy_turns: int = 1
    # the share of the policy that is the mirrored / turned average; the rest is the plain MLP
    policy_symmetry_weight: float = 1.0
    # > 1: the policy is the mean of the MLP at Delta s and at its horizontal position times this,
    # (1 + zoom) / 2 times the MLP's gain near the target (train/networks.py)
    policy_zoom: float = 1.0
    # the policy evaluated, kept as best and exported is the exponential moving average of the
    # trained one, this decay per training step (0: the trained weights themselves; the first
    # 1 / (1 - decay) training steps are averaged alike: train/ppo.py `moving_average`)
    policy_ema: float = 0.0
    max_devices_per_host: int = 0  # 0: the most local devices that split the worlds and batches evenly

    def validate(self):
        for name in ("num_timesteps", "num_envs", "num_eval_envs", "unroll_length", "batch_size",
                     "num_minibatches", "num_updates_per_batch"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(self.num_evals >= 2, "num_evals", f"must be >= 2 (initial and final), got {self.num_evals}")
        require(self.learning_rate > 0, "learning_rate", f"must be > 0, got {self.learning_rate}")
        require(self.learning_rate_schedule in LR_SCHEDULES, "learning_rate_schedule",
                f"must be one of {', '.join(LR_SCHEDULES)}, got {self.learning_rate_schedule!r}")
        require(self.desired_kl > 0, "desired_kl", f"must be > 0, got {self.desired_kl}")
        require(0 < self.discounting <= 1, "discounting", f"must be in (0, 1], got {self.discounting}")
        require(0 <= self.gae_lambda <= 1, "gae_lambda", f"must be in [0, 1], got {self.gae_lambda}")
        require(self.entropy_cost >= 0, "entropy_cost", f"must be >= 0, got {self.entropy_cost}")
        require(self.max_devices_per_host >= 0, "max_devices_per_host", "must be >= 0")
        require(self.noise_scale > 0, "noise_scale", f"must be > 0, got {self.noise_scale}")
        require(self.policy_init_scale > 0, "policy_init_scale", f"must be > 0, got {self.policy_init_scale}")
        require(0 <= self.policy_symmetry_weight <= 1, "policy_symmetry_weight",
                f"must be in [0, 1], got {self.policy_symmetry_weight}")
        require(self.policy_zoom >= 1, "policy_zoom", f"must be >= 1 (1: no zoom), got {self.policy_zoom}")
        require(0 <= self.policy_ema < 1, "policy_ema", f"must be in [0, 1) (0: no average), got {self.policy_ema}")
        require(self.policy_turns in POLICY_TURNS, "policy_turns",
                f"must be one of {', '.join(map(str, POLICY_TURNS))}, got {self.policy_turns}")
        require(self.policy_turns == 1 or not self.policy_mirror, "policy_turns",
                "a turn by 180 degrees after a mirror is the mirror of y, which sends the crossing followers"
                f" onto paths that meet: use policy_mirror=\"\" with policy_turns={self.policy_turns}")
        require(set(self.policy_mirror) <= set(MIRROR_AXES) and len(set(self.policy_mirror)) == len(self.policy_mirror),
                "policy_mirror", f"must be distinct letters of {MIRROR_AXES!r} (\"\" for none), got {self.policy_mirror!r}")
        require(all(h > 0 for h in self.policy_hidden + self.value_hidden), "policy_hidden",
                "layer sizes must be > 0")
        require(self.batch_size * self.num_minibatches % self.num_envs == 0, "batch_size",
                f"batch_size * num_minibatches = {self.batch_size * self.num_minibatches} must be a multiple "
                f"of num_envs = {self.num_envs} (whole unrolls per training step)")

    @property
    def env_steps_per_training_step(self) -> int:
        return self.batch_size * self.unroll_length * self.num_minibatches


@dataclasses.dataclass(frozen=True)
class CurriculumConfig:
    """The paper's two stages: `hold` (start near the hover point above the pad and hold it) for
    the first `hold_fraction` of the env steps, then the scenario itself (`land`). 0 skips stage 1,
    1 trains stage 1 only. Over the land stage the start may grow: `env.task.air_start_fraction`
    and `env.task.start_distance` are the values at its start and move linearly by `*_change`
    to its end (train/curriculum.py). Every value here is batched in a sweep."""
    hold_fraction: float = 0.2
    air_start_fraction_change: float = 0.0  # e.g. -0.3: env.task's 0.3 of air starts falls to none
    start_distance_change: float = 0.0  # m

    def validate(self):
        require(0 <= self.hold_fraction <= 1, "hold_fraction", f"must be in [0, 1], got {self.hold_fraction}")


@dataclasses.dataclass(frozen=True)
class DistributedConfig:
    """Multi-host data parallelism through `jax.distributed.initialize` (one process per host,
    each with its local devices; the trainer's mesh spans them all and averages gradients across
    all). Off: one process and its local devices."""
    enabled: bool = False
    coordinator_address: str = ""  # host:port of process 0
    num_processes: int = 1
    process_id: int = 0

    def validate(self):
        if not self.enabled:
            return
        require(":" in self.coordinator_address, "coordinator_address",
                f"must be host:port of process 0, got {self.coordinator_address!r}")
        require(self.num_processes >= 1, "num_processes", f"must be >= 1, got {self.num_processes}")
        require(0 <= self.process_id < self.num_processes, "process_id",
                f"must be in [0, {self.num_processes}), got {self.process_id}")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    env: EnvConfig = EnvConfig()
    ppo: PPOConfig = PPOConfig()
    curriculum: CurriculumConfig = CurriculumConfig()
    distributed: DistributedConfig = DistributedConfig()
    seed: int = 0
    keep_checkpoints: int = 3

    def validate(self):
        require(self.keep_checkpoints >= 1, "keep_checkpoints", "must be >= 1")
        require(self.env.task.stage == "land", "env.task.stage",
                "is set per curriculum stage; leave it 'land' and use curriculum.hold_fraction")
        task, c = self.env.task, self.curriculum
        end = task.air_start_fraction + c.air_start_fraction_change
        require(0 <= end <= 1, "curriculum.air_start_fraction_change",
                f"takes env.task.air_start_fraction to {end:g}, outside [0, 1]")
        end = task.start_distance + c.start_distance_change
        reach = 0.5 * end + task.start_jitter + 0.5 * task.start_separation
        require(end >= 0 and reach < task.bounds_xy, "curriculum.start_distance_change",
                f"takes env.task.start_distance to {end:g}: the start line must stay inside bounds_xy = "
                f"{task.bounds_xy} and the distance >= 0")


# Keys a sweep trains batched (train/ppo.py `Hyper`): numbers that enter the traced program only.
BATCHED_PPO_KEYS = ("learning_rate", "desired_kl", "entropy_cost", "discounting", "gae_lambda", "clipping_epsilon",
                    "reward_scaling", "max_grad_norm", "policy_ema")
# the start curriculum: the stage boundary, and the start geometry at the land stage's start and its change
BATCHED_CURRICULUM_KEYS = ("curriculum.hold_fraction", "env.task.air_start_fraction",
                           "curriculum.air_start_fraction_change", "env.task.start_distance",
                           "curriculum.start_distance_change", "env.task.hold_radius",
                           "env.task.layout_yaw_range")
BATCHED_KEYS = (("seed",) + tuple(f"ppo.{k}" for k in BATCHED_PPO_KEYS)
                + tuple(f"env.reward.{w}" for w in REWARD_WEIGHTS) + BATCHED_CURRICULUM_KEYS)
# Keys that shape the program (a sweep's members differing there train one group after another):
# examples for `sweep --help` and docs/sweep.md; every key not batched is one.
GROUPING_EXAMPLES = ("ppo.num_envs", "ppo.batch_size", "ppo.num_minibatches", "ppo.unroll_length",
                     "ppo.num_timesteps", "ppo.num_evals", "ppo.policy_hidden", "ppo.value_hidden",
                     "ppo.learning_rate_schedule", "env.task.scenario", "env.task.episode_s", "env.task.hover_height",
                     "env.reward.proximity_radius", "env.system.*")
