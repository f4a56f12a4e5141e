"""The aerodynamics of system.aero on the team: ground effect under each rotor (over the terrain
or a leader pad), downwash between followers and drag in wind and gusts (sim/aero.py's models),
applied as external forces on the follower bodies before each `mjx.step`."""
from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from morpholander_jax.sim import aero, terrain
from morpholander_jax.sim.aero import AeroState


class AeroForces:
    """Team's aerodynamics part: the rotors' height above the surface and the external forces."""

    def rotor_heights(self, model: mjx.Model, data: mjx.Data) -> jax.Array:
        """[F, 4] height (m) of each rotor above the surface right below it: the terrain, or the
        top of a leader pad where the rotor is over that pad."""
        ix = self.index
        sx, sy, _, _ = self.hfield_size
        rotor = data.site_xpos[ix.follower_rotor_site]  # [F, 4, 3]
        ground = terrain.height_at(self.heights_of(model), rotor[..., :2], sx, sy)
        pads = data.site_xpos[ix.pad_site]  # [2, 3] top centres
        rot = data.xmat[ix.leader_body]  # leader base to world
        local = jnp.einsum("ji,fkpj->fkpi", rot, rotor[:, :, None, :] - pads)  # [F, 4, 2, 3] in the pad frame
        over = jnp.all(jnp.abs(local[..., :2]) < self.pad_half_size, axis=-1) & (local[..., 2] > 0)
        surface = jnp.maximum(ground, jnp.max(jnp.where(over, pads[:, 2], -jnp.inf), axis=-1))
        return rotor[..., 2] - surface

    def _aero_step(self):
        """(model, data, aero state) -> (data with xfrc_applied on the followers, next aero state)."""
        ix, acfg = self.index, self.cfg.aero
        dt = 1.0 / self.cfg.physics_hz

        def external(model, data, wind: AeroState):
            s = self.sensors(data)
            rot = data.xmat[ix.follower_body]  # [F, 3, 3]
            thrust = data.actuator_force[ix.follower_act]  # [F, 4] rotor thrusts (N)
            force = jnp.zeros((ix.n_followers, 3))
            torque = jnp.zeros((ix.n_followers, 3))
            if acfg.ground_effect > 0:
                extra = aero.ground_effect_thrust(acfg, thrust, self.rotor_heights(model, data))  # [F, 4]
                f_rotor = extra[..., None] * rot[:, None, :, 2]  # along each body z, [F, 4, 3]
                arm = data.site_xpos[ix.follower_rotor_site] - data.xipos[ix.follower_body][:, None]
                force = force + f_rotor.sum(axis=1)
                torque = torque + jnp.cross(arm, f_rotor).sum(axis=1)
            if acfg.downwash > 0:
                force = force + aero.downwash_force(acfg, s.pos, thrust.sum(-1))
            if acfg.drag > 0:
                wind = aero.gust_step(acfg, wind, dt) if acfg.gust_std > 0 else wind
                force = force + aero.drag_force(acfg, rot, s.vel, wind.wind + wind.gust)
            xfrc = data.xfrc_applied.at[ix.follower_body].set(jnp.concatenate([force, torque], axis=-1))
            return data.replace(xfrc_applied=xfrc), wind

        return external
