"""The landing task as a Brax environment over the team step (system/team.py).

One world: the leader and F followers. Each policy step (default 50 Hz) takes a velocity
set-point per follower, runs `substeps` physics ticks of the team step (PID cascade, levelling,
`mjx.step`) and returns, per follower, the paper's observation Delta s = s_p - s: position,
velocity and acceleration of its landing point minus its own (9 values). The landing point is the
assigned pad's centre lifted by the follower's half height (where its centre rests when down),
raised by `hover_height` while the scenario asks for a hover.

Shapes: obs['state'] [F * 9] (followers major), obs['privileged_state'] [F * 15 + 6],
action [F * 3] in [-1, 1] (scaled by task.action_max), reward and done [].

Episode ends: every follower landed or a crash (terminal), or the time limit, which brax's
EpisodeWrapper marks as a truncation (the env itself never ends an episode on time, so the value
there is bootstrapped). A follower's motors stop at its touchdown, the first step it rests on
its pad within task.touchdown_radius of the centre (the landing rule of envs/episode_end.py), for
the rest of the episode, as a Crazyflie lands: it has landed once it has rested there for
land_hold_s.

The model is `self.sys`; brax's domain-randomization wrapper swaps it for each world's model
(terrain, masses, motor lag) while tracing, so reset and step read it there and nowhere else.
The reward weights are `self.reward_weights` (the config's); `with_reward_weights` gives the same
env under other, possibly traced, weights (a sweep member's), so the reward and the logged
`reward/<term>` always come from one set of weights.
Likewise the start curriculum (the stage, air starts, start
distance, hold radius: envs/scenarios.py CURRICULUM) is `self.curriculum`, and
`with_curriculum` gives the env under other, possibly traced, values (a member's at its current
env step): a reset draws its start with them and keeps the episode's stage in `info['hold']`, so
an episode keeps its stage to its end.
"""
from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from morpholander_jax.config import validate
from morpholander_jax.envs import episode_end, scenarios
from morpholander_jax.envs.config import SCENARIOS, EnvConfig
from morpholander_jax.envs.rewards import TERMS, RewardInputs, reward_terms, weights_of
from morpholander_jax.sim import terrain
from morpholander_jax.system import Team, TeamState, quat_tilt

OBS_LAYOUT = ("dx", "dy", "dz", "dvx", "dvy", "dvz", "dax", "day", "daz")
ACTION_LAYOUT = ("vx", "vy", "vz")


def _finite(tree) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(leaves))


class LandingEnv(Env):
    """Land every follower on its assigned pad of the leader (scenario and stage from config)."""

    def __init__(self, cfg: EnvConfig = EnvConfig()):
        validate(cfg)
        self.cfg = cfg
        self.team = Team(cfg.system)
        self.sys: mjx.Model = self.team.mjx_model
        ix = self.team.index
        self.n_followers = F = ix.n_followers
        pads = [(i + 1) % 2 if cfg.task.cross else i % 2 for i in range(F)]
        self.assigned_pad = np.array(pads)  # [F] pad index of each follower
        self.policy_dt = 1.0 / cfg.task.policy_hz
        self.rest_z = self.team.hull_half_height
        self.pad_half = float(self.team.mj_model.geom_size[ix.pad_geom[0], 0])
        # the touchdown rule's radius (task.touchdown_radius; the pad's half width when 0 or larger)
        r = cfg.task.touchdown_radius
        self.touchdown_radius = self.pad_half if r <= 0 else min(r, self.pad_half)
        self.hover_at = scenarios.hover_schedule(cfg)  # (tick, scenario, hold) -> 1.0 while the target is the hover point
        self._drive = scenarios.glide_drive(cfg, self.team)
        self.reward_weights = weights_of(cfg.reward)
        self.curriculum = scenarios.curriculum_of(cfg.task)

    def with_reward_weights(self, weights: dict) -> "LandingEnv":
        """This env with other reward weights (name -> [] number, may be traced)."""
        env = copy.copy(self)
        env.reward_weights = dict(weights)
        return env

    def with_curriculum(self, values: dict) -> "LandingEnv":
        """This env with another start curriculum (scenarios.CURRICULUM -> [] number, may be traced)."""
        env = copy.copy(self)
        env.curriculum = dict(values)
        return env

    # --- brax Env interface ----------------------------------------------------------------
    @property
    def observation_size(self):
        F = self.n_followers
        return {"state": (F * 9,), "privileged_state": (F * 15 + 6,)}

    @property
    def action_size(self) -> int:
        return self.n_followers * 3

    @property
    def backend(self) -> str:
        return "mjx"

    # --- observation -----------------------------------------------------------------------
    def landing_points(self, data: mjx.Data, hover: jax.Array) -> jax.Array:
        """[F, 3] world position each follower's centre should reach (hover: lifted)."""
        pads = self.team.pad_pos(data)[self.assigned_pad]
        return pads + jnp.array([0.0, 0.0, 1.0]) * (self.rest_z + hover * self.cfg.task.hover_height)

    def _kinematics(self, data: mjx.Data, info: dict, hover: jax.Array):
        """Target and own position, velocity, acceleration [F, 3] each, by finite differences at
        the policy rate for the target and the accelerations (as an onboard estimator would)."""
        s = self.team.sensors(data)
        tgt = self.landing_points(data, hover)
        dt = self.policy_dt
        tgt_vel = (tgt - info["prev_target"]) / dt
        tgt_acc = (tgt_vel - info["prev_target_vel"]) / dt
        acc = (s.vel - info["prev_vel"]) / dt
        return (tgt, tgt_vel, tgt_acc), (s.pos, s.vel, acc), s

    def _observe(self, data, info, hover, key):
        (tp, tv, ta), (p, v, a), s = self._kinematics(data, info, hover)
        r = self.cfg.randomize
        kp, kv, ka = jax.random.split(key, 3)
        F = self.n_followers
        p_hat = p + r.pos_noise * jax.random.normal(kp, (F, 3))
        v_hat = v + r.vel_noise * jax.random.normal(kv, (F, 3))
        a_hat = a + r.acc_noise * jax.random.normal(ka, (F, 3))
        delta = jnp.concatenate([tp - p_hat, tv - v_hat, ta - a_hat], axis=-1)  # [F, 9]
        true_delta = jnp.concatenate([tp - p, tv - v, ta - a], axis=-1)
        return delta, true_delta, (tp, tv), s

    def _privileged(self, true_delta, s, heights, rest, data, frac, scenario, hover):
        """The critic's view [F * 15 + 6]: noiseless Delta s, attitude, terrain clearance and rest
        [F] (the share of land_hold_s each follower has rested on its pad: 1 once landed) of every
        follower, the leader's tilt, the episode's elapsed fraction, its scenario (one-hot [3])
        and whether the target is the hover point."""
        sx, sy, _, _ = self.team.hfield_size
        clearance = s.pos[:, 2] - terrain.height_at(heights, s.pos[:, :2], sx, sy)
        extra = jnp.concatenate([s.quat, clearance[:, None], rest[:, None]], axis=-1)
        tilt = quat_tilt(self.team.leader_quat(data))
        episode = jnp.stack([tilt, jnp.asarray(frac, jnp.float32), hover])
        return jnp.concatenate([true_delta.reshape(-1), extra.reshape(-1), episode,
                                jax.nn.one_hot(scenario, len(SCENARIOS))])

    # --- reset -----------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        model = self.sys
        heights = self.team.heights_of(model)
        k_start, k_obs, k_next, k_scenario = jax.random.split(rng, 4)
        scenario = scenarios.draw_scenario(self.cfg, heights, k_scenario)
        now = self.curriculum
        start = scenarios.sample_start(self.cfg, self.team, self.assigned_pad, k_start, heights, scenario, now)
        ts = self.team.init(model, heights, start.follower_pos, start.leader_xy, start.leader_yaw,
                            follower_yaw=start.follower_yaw, hover=start.hover,
                            key=jax.random.fold_in(rng, 7))  # the episode's wind (system.aero)
        F = self.n_followers
        hold = jnp.asarray(now["hold"], jnp.float32)  # the episode's stage (1.0: hold), kept to its end
        hover = self.hover_at(jnp.zeros((), jnp.int32), scenario, hold)
        tgt = self.landing_points(ts.data, hover)
        sensed = self.team.sensors(ts.data)
        info = {
            "rng": k_next,
            "tick": jnp.zeros((), jnp.int32),
            "scenario": scenario,
            "hold": hold,
            "prev_target": tgt,
            "prev_target_vel": jnp.zeros((F, 3)),
            "prev_vel": sensed.vel,
            "prev_delta": tgt - sensed.pos,
            "rest_ticks": jnp.zeros((F,), jnp.int32),
            "down": jnp.zeros((F,), bool),
            "landed": jnp.zeros((F,), bool),
            "glide_start": start.leader_pose,
            "glide_goal": start.glide_goal,
        }
        delta, true_delta, _, s = self._observe(ts.data, info, hover, k_obs)
        obs = {"state": delta.reshape(-1),
               "privileged_state": self._privileged(true_delta, s, heights, jnp.zeros(F), ts.data, 0.0, scenario,
                                                    hover)}
        metrics = {f"reward/{name}": jnp.zeros(()) for name in TERMS}
        metrics.update({name: jnp.zeros(()) for name in self.episode_metric_names()})
        return State(pipeline_state=ts, obs=obs, reward=jnp.zeros(()), done=jnp.zeros(()), metrics=metrics,
                     info=info)

    @staticmethod
    def episode_metric_names() -> tuple[str, ...]:
        """Metrics set only on an episode's last step (their episode sum is the final value)."""
        return ("landed_fraction", "success", "crash", "blowup", "landing_error_cm", "time_to_land_s", "landed_count",
                "landed_shift_cm_total") + tuple(
            f"crash/{c}" for c in episode_end.CRASH_CAUSES)

    # --- step ------------------------------------------------------------------------------
    def _physics(self, model, ts: TeamState, tick, vel_sp, armed, glide_start, glide_goal, scenario):
        """`substeps` physics ticks at fixed set-points vel_sp [F, 3], the motors of followers not
        `armed` [F] stopped; the leader glide (relocated episodes only) overrides its base pose
        before each tick."""
        def body(carry, _):
            ts, tick = carry
            ts = self._drive(ts, tick, glide_start, glide_goal, scenario)
            return (self.team.step(model, ts, vel_sp, armed), tick + 1), None

        (ts, tick), _ = jax.lax.scan(body, (ts, tick), None, length=self.cfg.substeps)
        return ts, tick

    def step(self, state: State, action: jax.Array) -> State:
        cfg, team = self.cfg, self.team
        task = cfg.task
        F = self.n_followers
        model = self.sys
        heights = team.heights_of(model)
        info = dict(state.info)
        vel_sp = jnp.clip(action.reshape(F, 3), -1.0, 1.0) * task.action_max

        scenario = info["scenario"]
        ts, tick = self._physics(model, state.pipeline_state, info["tick"], vel_sp, ~info["down"],
                                 info["glide_start"], info["glide_goal"], scenario)

        # A physics blow-up ends this world's episode and keeps its last finite state.
        ok = _finite((ts.data.qpos, ts.data.qvel, ts.data.act))
        ts = jax.tree.map(lambda new, old: jnp.where(ok, new, old), ts, state.pipeline_state)

        key, k_obs = jax.random.split(info["rng"])
        hover = self.hover_at(tick, scenario, info["hold"])
        delta, true_delta, (tp, tv), s = self._observe(ts.data, info, hover, k_obs)

        # Landing: the motors stop at the first step resting on the assigned pad (touchdown); landed
        # after resting there for land_hold_s.
        horiz = jnp.linalg.norm(s.pos[:, :2] - tp[:, :2], axis=-1)
        resting = episode_end.resting(horiz, s.pos[:, 2] - tp[:, 2], jnp.linalg.norm(s.vel, axis=-1), hover,
                                    self.touchdown_radius, task.land_height, task.land_speed)
        rest_ticks = jnp.where(resting, info["rest_ticks"] + cfg.substeps, 0)
        hold_ticks = round(task.land_hold_s * cfg.system.physics_hz)
        down = info["down"] | resting
        landed = info["landed"] | (rest_ticks >= hold_ticks)
        landed_now = (landed & ~info["landed"]).astype(jnp.float32)

        causes = episode_end.crash_causes(cfg, team, ts.data, s, heights)
        crash = jnp.any(jnp.stack(list(causes.values()))) | ~ok
        done = jnp.all(landed) | crash  # the time limit is EpisodeWrapper's (a truncation)
        timeout = tick >= cfg.episode_steps * cfg.substeps

        terms = reward_terms(self.reward_weights, cfg.reward, RewardInputs(
            true_delta, info["prev_delta"], vel_sp, s.pos, (~info["down"]).astype(jnp.float32), landed_now,
            crash.astype(jnp.float32), self.policy_dt, hover))
        terms = {name: jnp.where(ok, value, 0.0) for name, value in terms.items()}
        reward = sum(terms.values())

        info.update(rng=key, tick=tick, prev_target=tp, prev_target_vel=tv, prev_vel=s.vel, prev_delta=true_delta[:, :3],
                    rest_ticks=rest_ticks, down=down, landed=landed)
        end = (done | timeout).astype(jnp.float32)  # the episode's last step: its metrics are set
        metrics = dict(state.metrics)  # keep keys wrappers add (brax's evaluator adds "reward")
        metrics.update({f"reward/{name}": value for name, value in terms.items()})
        metrics.update(
            landed_fraction=end * jnp.mean(landed),
            success=end * jnp.all(landed),
            crash=end * (crash & ok),
            blowup=end * ~ok,
            landing_error_cm=end * 100.0 * jnp.mean(horiz),
            time_to_land_s=end * jnp.where(jnp.all(landed), tick / cfg.system.physics_hz, task.episode_s),
            # the evaluation's landing shift: the summed horizontal offsets of the followers landed, and their count
            landed_count=end * jnp.sum(landed),
            landed_shift_cm_total=end * 100.0 * jnp.sum(jnp.where(landed, horiz, 0.0)),
        )
        metrics.update({f"crash/{c}": end * (hit & ok) for c, hit in causes.items()})
        frac = tick / (cfg.episode_steps * cfg.substeps)
        obs = {"state": jnp.where(ok, delta, 0.0).reshape(-1),
               "privileged_state": self._privileged(true_delta, s, heights, jnp.minimum(rest_ticks / hold_ticks, 1.0),
                                                    ts.data, frac, scenario, hover)}
        obs = jax.tree.map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), obs)
        return state.replace(pipeline_state=ts, obs=obs, reward=reward, done=done.astype(jnp.float32),
                             metrics=metrics, info=info)
