"""Drive a Crazyflie with an exported policy through cflib's velocity set-point command.

    python examples/cflib_fly.py --policy runs/default/policy.npz                 # offline (recorder)
    python examples/cflib_fly.py --policy policy.npz --uri radio://0/80/2M/E7E7E7E7E7  # a real drone

Each control tick (the policy's rate, 50 Hz by default) the loop reads the follower's position
estimate and the pad's position, forms the policy's 9-vector Delta s = pad - own (position,
velocity, acceleration; velocity and acceleration by finite differences, as in training), and
sends `commander.send_velocity_world_setpoint(vx, vy, vz, yawrate=0)`; the firmware's PID cascade
does the rest, exactly as in simulation. At the end it sends a stop set-point.

Offline, the radio link is replaced by `Recorder` (it keeps every command) and the drone by a
point mass that follows the commanded velocity through a first-order lag: no cflib, no radio.
Online you supply the estimates (e.g. from cflib's logging of `stateEstimate.x/y/z` and a motion
capture of the pad); `--pad` gives a fixed pad position for a first test.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

from morpholander_jax.policy_numpy import NumpyPolicy


class Recorder:
    """Stands in for cflib's Commander: records (vx, vy, vz, yawrate) of every set-point."""

    def __init__(self):
        self.setpoints: list[tuple[float, float, float, float]] = []
        self.stopped = False

    def send_velocity_world_setpoint(self, vx: float, vy: float, vz: float, yawrate: float) -> None:
        self.setpoints.append((vx, vy, vz, yawrate))

    def send_stop_setpoint(self) -> None:
        self.stopped = True


class PointMass:
    """Offline stand-in for the drone: velocity follows the set-point with time constant tau."""

    def __init__(self, pos, tau: float = 0.15):
        self.pos = np.asarray(pos, np.float64)
        self.vel = np.zeros(3)
        self.tau = tau

    def advance(self, setpoint: np.ndarray, dt: float) -> None:
        self.vel += (setpoint - self.vel) * min(1.0, dt / self.tau)
        self.pos += self.vel * dt


class DeltaS:
    """The policy's observation from successive position estimates (finite differences)."""

    def __init__(self, dt: float):
        self.dt = dt
        self.prev = None  # (pad pos, pad vel, own pos, own vel)

    def __call__(self, pad: np.ndarray, own: np.ndarray) -> np.ndarray:
        if self.prev is None:
            self.prev = (pad, np.zeros(3), own, np.zeros(3))
        p_pad, v_pad_prev, p_own, v_own_prev = self.prev
        v_pad, v_own = (pad - p_pad) / self.dt, (own - p_own) / self.dt
        a_pad, a_own = (v_pad - v_pad_prev) / self.dt, (v_own - v_own_prev) / self.dt
        self.prev = (pad, v_pad, own, v_own)
        return np.concatenate([pad - own, v_pad - v_own, a_pad - a_own])


def fly(policy: NumpyPolicy, commander, read_own, read_pad, seconds: float, advance=None, realtime: bool = False
        ) -> list[np.ndarray]:
    """The control loop; `advance(setpoint, dt)` steps an offline model. Returns the observations."""
    dt = 1.0 / policy.header.get("policy_hz", 50)
    delta = DeltaS(dt)
    observations = []
    for _ in range(round(seconds / dt)):
        t0 = time.monotonic()
        obs = delta(np.asarray(read_pad(), np.float64), np.asarray(read_own(), np.float64))
        vx, vy, vz = policy.act(obs)
        commander.send_velocity_world_setpoint(float(vx), float(vy), float(vz), 0.0)
        observations.append(obs)
        if advance is not None:
            advance(np.array([vx, vy, vz]), dt)
        if realtime:
            time.sleep(max(0.0, dt - (time.monotonic() - t0)))
    commander.send_stop_setpoint()
    return observations


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=pathlib.Path, required=True)
    p.add_argument("--uri", default=None, help="Crazyflie radio URI; omitted: offline with a recorder")
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--pad", type=float, nargs=3, default=(0.0, 0.0, 0.15), help="pad landing point (m)")
    p.add_argument("--start", type=float, nargs=3, default=(1.5, 0.4, 0.05), help="offline start (m)")
    args = p.parse_args(argv)
    policy = NumpyPolicy.load(args.policy)
    pad = np.array(args.pad)
    if args.uri is None:
        drone, rec = PointMass(args.start), Recorder()
        fly(policy, rec, lambda: drone.pos.copy(), lambda: pad, args.seconds, advance=drone.advance)
        print(f"offline: {len(rec.setpoints)} set-points recorded, final position {np.round(drone.pos, 3)}, "
              f"distance to pad {np.linalg.norm(drone.pos - pad):.3f} m")
        return 0
    import cflib.crtp  # only needed on the real link
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.log import LogConfig
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

    cflib.crtp.init_drivers()
    own = np.zeros(3)
    with SyncCrazyflie(args.uri, cf=Crazyflie(rw_cache="./cache")) as scf:
        log = LogConfig(name="pos", period_in_ms=10)
        for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"):
            log.add_variable(v, "float")
        log.data_received_cb.add_callback(
            lambda ts, data, cfg: own.__setitem__(slice(None), [data["stateEstimate.x"], data["stateEstimate.y"],
                                                                 data["stateEstimate.z"]]))
        scf.cf.log.add_config(log)
        log.start()
        fly(policy, scf.cf.commander, lambda: own.copy(), lambda: pad, args.seconds, realtime=True)
        log.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
