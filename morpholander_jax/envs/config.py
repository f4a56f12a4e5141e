"""Configuration of the landing task: scenario, timing, termination, rewards, randomization.

All values are plain frozen dataclasses (see morpholander_jax.config), so every field can be set
from the command line as `env.task.start_distance=1.0` and swept by `sweep`.
"""
from __future__ import annotations

import dataclasses
import math

from morpholander_jax.config import require
from morpholander_jax.system import SystemConfig

SCENARIOS = ("even", "uneven", "relocated")  # the paper's three experiments, in this order (ids 0, 1, 2)
MIX = "mix"  # task.scenario: every scenario in one batch of worlds (TaskConfig)
STAGES = ("hold", "land")


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Scenario geometry, policy rate and episode ends.

    even: leader on flat ground; followers start on the ground `start_distance` from the leader,
      `start_separation` apart, each assigned to the opposite pad so their paths cross.
    uneven: the same on random terrain, the leader levelled by Algorithm 1 during the episode.
    relocated: followers start on the pads, hover `hover_height` above them while the leader glides
      `relocate_distance` to a new position and halts, then land.
    mix: all three in one batch: every third world has rough terrain and runs `uneven`, the other
      worlds are flat and draw `relocated` (odds `relocated_share`) or `even` at each episode's reset.
    Stage `hold` (curriculum stage 1): start within `hold_radius` of the hover point above the
    assigned pad and hold it; `land` (stage 2): the scenario above, the target is the pad, and
    `air_start_fraction` of the even / uneven episodes start hovering as in stage 1 instead of on
    the ground (a training curriculum: evaluation always starts on the ground).
    """
    scenario: str = "even"
    stage: str = "land"
    policy_hz: int = 50
    episode_s: float = 8.0
    action_max: float = 1.0  # m/s per axis
    start_distance: float = 1.5  # m, leader centre to the followers' start line (centred on the terrain)
    start_separation: float = 0.75  # m, between followers
    start_jitter: float = 0.1  # m, uniform radius around each nominal start
    cross: bool = True  # follower i lands on pad (i + 1) % 2: the paths cross
    leader_jitter: float = 0.1  # m, uniform radius of the leader's start around the origin
    leader_yaw_range: float = math.pi / 6  # rad, uniform +-
    # rad, uniform +-: the whole start layout (leader, start line, hover points, relocation) turned
    # about the terrain centre, so that no approach direction is preferred. Training only: the
    # protocol and the training evaluations use the paper's layout (0).
    layout_yaw_range: float = 0.0
    hover_height: float = 0.3  # m above the landing point
    hold_radius: float = 0.3  # m, stage-1 start radius around the hover point
    air_start_fraction: float = 0.3  # share of stage-2 even / uneven episodes that start hovering as in stage 1
    relocated_share: float = 0.5  # mix: the odds that a flat world's episode is `relocated` (else `even`)
    relocate_distance: float = 0.5  # m
    relocate_at: float = 1.5  # s after reset
    relocate_s: float = 2.0  # s of gliding
    relocate_lift: float = 0.05  # m, foot clearance while gliding
    descend_after: float = 0.5  # s after the leader halts before the target drops to the pad
    land_height: float = 0.01  # m, |dz| to the resting point that counts as down
    land_speed: float = 0.05  # m/s, resting
    # m from the pad's centre within which resting stops the motors (touchdown) and counts toward
    # landed; 0: the pad's half width. Smaller: a follower resting off-centre keeps flying.
    touchdown_radius: float = 0.0
    land_hold_s: float = 0.5  # s resting on the pad that ends a follower's landing
    crash_tilt: float = 1.2  # rad
    crash_speed: float = 1.0  # m/s at a contact with the terrain
    bounds_xy: float = 1.58  # m, the terrain half size is 1.6
    bounds_z: float = 2.5  # m above the leader's start

    def validate(self):
        require(self.scenario in SCENARIOS + (MIX,), "scenario",
                f"must be one of {SCENARIOS + (MIX,)}, got {self.scenario!r}")
        require(self.stage in STAGES, "stage", f"must be one of {STAGES}, got {self.stage!r}")
        require(self.policy_hz > 0, "policy_hz", f"must be > 0, got {self.policy_hz}")
        require(self.episode_s > 0, "episode_s", f"must be > 0, got {self.episode_s}")
        require(self.action_max > 0, "action_max", f"must be > 0, got {self.action_max}")
        for name in ("start_distance", "start_separation", "start_jitter", "leader_jitter", "hover_height",
                     "hold_radius", "relocate_distance", "relocate_at", "relocate_s", "relocate_lift",
                     "descend_after", "leader_yaw_range", "layout_yaw_range", "touchdown_radius"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        for name in ("land_height", "land_speed", "land_hold_s", "crash_tilt", "crash_speed",
                     "bounds_xy", "bounds_z"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(0 <= self.relocated_share <= 1, "relocated_share", f"must be in [0, 1], got {self.relocated_share}")
        require(0 <= self.air_start_fraction <= 1, "air_start_fraction",
                f"must be in [0, 1], got {self.air_start_fraction}")
        require(0.5 * self.start_distance + self.start_jitter + 0.5 * self.start_separation < self.bounds_xy,
                "start_distance", f"the start line must stay inside bounds_xy = {self.bounds_xy}")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward's terms, each named like its term (envs/rewards.py), and their shapes
    (radii, below_scale, approach_speed, approach_time, approach_split).

    The paper's r = -e_d - alpha e_v - beta e_a - gamma e_u + xi [e_d < 5 cm] is `distance`,
    `velocity` (alpha), `acceleration` (beta), `effort` (gamma) and `proximity` (xi), with the
    paper's weights 1, 0.2, 0.01, 0.05 and 1. The defaults pay the approach (closing speed),
    precision near the target and the landing (more nearer the pad's centre), and charge crowding
    the other follower and a crash (docs/decisions.md: what each was measured against).
    """
    distance: float = 0.0  # weight of -e_d per step (the paper's 1)
    velocity: float = 0.0  # alpha, weight of -e_v (the paper's 0.2)
    acceleration: float = 0.0  # beta, weight of -e_a (the paper's 0.01)
    effort: float = 0.05  # gamma, weight of -e_u
    proximity: float = 0.0  # xi, bonus per step while e_d < proximity_radius (the paper's 1)
    proximity_radius: float = 0.05  # m
    approach: float = 1.0  # per m/s of closing speed on the landing point
    below_scale: float = 3.0  # the approach term counts a height below the landing point this many times
    approach_speed: float = 0.5  # m/s, the closing speed beyond which the approach term pays no more
    # s: near the landing point the paid closing speed is also capped at e_w / approach_time (its
    # distance before the step over this time), so arriving fast pays no more than settling; 0: off
    approach_time: float = 0.0
    # True: the horizontal distance and the height difference are two closing speeds, each capped
    # on its own, so that lining up over the pad pays during a descent that already earns the cap
    approach_split: bool = False
    precision: float = 0.5  # peak of exp(-e_d / precision_radius) per step
    precision_radius: float = 0.01  # m, e-folding distance of the precision term
    tracking: float = 0.0  # peak of exp(-e_d / tracking_radius) per step while the target is the hover point
    tracking_radius: float = 0.1  # m, e-folding distance of the tracking term
    landed: float = 20.0  # once per landing
    centred: float = 20.0  # once per landing, times max(0, 1 - horizontal offset / centred_radius)
    centred_radius: float = 0.06  # m, the offset from the pad's centre beyond which a landing pays landed alone
    pinpoint: float = 0.0  # once per landing, times exp(-horizontal offset / pinpoint_radius)
    pinpoint_radius: float = 0.01  # m, e-folding offset of the pinpoint term
    separation: float = 1.0  # per step, weight of -max(0, 1 - d / separation_radius) per other follower
    separation_radius: float = 0.2  # m, centre distance below which two followers pay the separation cost
    crashed: float = 20.0  # once per crash

    def validate(self):
        for name in REWARD_WEIGHTS:
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        require(self.proximity_radius > 0, "proximity_radius", "must be > 0")
        require(self.precision_radius > 0, "precision_radius", "must be > 0")
        require(self.tracking_radius > 0, "tracking_radius", "must be > 0")
        require(self.centred_radius > 0, "centred_radius", "must be > 0")
        require(self.pinpoint_radius > 0, "pinpoint_radius", "must be > 0")
        require(self.separation_radius > 0, "separation_radius", "must be > 0")
        require(self.below_scale >= 1, "below_scale", f"must be >= 1, got {self.below_scale}")
        require(self.approach_speed > 0, "approach_speed", f"must be > 0, got {self.approach_speed}")
        require(self.approach_time >= 0, "approach_time", f"must be >= 0, got {self.approach_time}")


# The weights of RewardConfig, named like the terms they weigh (radii, below_scale, approach_speed,
# approach_time, approach_split are not).
REWARD_WEIGHTS = ("distance", "velocity", "acceleration", "effort", "proximity", "approach", "precision",
                  "tracking", "separation", "landed", "centred", "pinpoint", "crashed")


@dataclasses.dataclass(frozen=True)
class RandomizeConfig:
    """Per-world domain randomization (drawn once per world by brax's randomization_fn) and noise."""
    mass: float = 0.1  # relative +- of each follower's mass
    motor_tau: float = 0.2  # relative +- of the rotor lag time constant
    pos_noise: float = 0.002  # m, std of the follower position estimate in the observation
    vel_noise: float = 0.02  # m/s
    acc_noise: float = 0.1  # m/s^2

    def validate(self):
        require(0 <= self.mass < 1, "mass", f"must be in [0, 1), got {self.mass}")
        require(0 <= self.motor_tau < 1, "motor_tau", f"must be in [0, 1), got {self.motor_tau}")
        for name in ("pos_noise", "vel_noise", "acc_noise"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    system: SystemConfig = SystemConfig()
    task: TaskConfig = TaskConfig()
    reward: RewardConfig = RewardConfig()
    randomize: RandomizeConfig = RandomizeConfig()

    def validate(self):
        require(self.system.physics_hz % self.task.policy_hz == 0, "task.policy_hz",
                f"must divide system.physics_hz = {self.system.physics_hz}, got {self.task.policy_hz}")

    @property
    def substeps(self) -> int:
        return self.system.physics_hz // self.task.policy_hz

    @property
    def episode_steps(self) -> int:
        return max(1, round(self.task.episode_s * self.task.policy_hz))
