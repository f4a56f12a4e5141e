"""Scene assembly (leader + N followers + heightfield) and name-based index lookup.

Everything downstream addresses the model through `SceneIndex`, built once from names, never
through hand-written slice offsets.
"""
from __future__ import annotations

import dataclasses
import pathlib

import mujoco
import numpy as np

# The MJCF files are package data: found next to the code wherever the package is installed.
MODELS = pathlib.Path(__file__).resolve().parents[1] / "models"
LEG_JOINTS = ("shoulder", "hip", "knee")
N_LEGS = 4
ROTORS = ("m1", "m2", "m3", "m4")
N_PADS = 2


def follower_prefix(i: int) -> str:
    return f"cf{i}/"


def build_spec(n_followers: int = 2) -> mujoco.MjSpec:
    """The scene of morpholander_jax/models/scene.xml with `n_followers` Crazyflies (cf0, cf1, ...).

    Followers beyond the two of scene.xml are attached in a row behind them, 40 cm apart; their
    start positions are set per episode anyway.
    """
    if n_followers < 1:
        raise ValueError(f"n_followers must be >= 1, got {n_followers}")
    spec = mujoco.MjSpec.from_file(str(MODELS / "scene.xml"))
    existing = [b for b in spec.bodies if b.name.startswith("cf") and b.name.endswith("/crazyflie")]
    for body in existing[n_followers:]:
        spec.delete(body)
    for i in range(len(existing), n_followers):
        child = mujoco.MjSpec.from_file(str(MODELS / "crazyflie.xml"))
        frame = spec.worldbody.add_frame(pos=[1.5 + 0.4 * (i // 2), 0.375 * (1 if i % 2 == 0 else -1), 0.0])
        frame.attach_body(child.body("crazyflie"), follower_prefix(i), "")
    return spec


def load_model(n_followers: int = 2, max_contacts: int = 0) -> mujoco.MjModel:
    """The compiled scene. `max_contacts` > 0 sets MJX's `max_contact_points`: the deepest that
    many contacts are kept each tick (C MuJoCo ignores it); 0 keeps all MJX allocates."""
    spec = build_spec(n_followers)
    if max_contacts > 0:
        spec.add_numeric(name="max_contact_points", data=[max_contacts])
    return spec.compile()


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    idx = mujoco.mj_name2id(model, kind, name)
    if idx < 0:
        raise KeyError(f"model has no {kind.name[6:].lower()} named '{name}'")
    return idx


@dataclasses.dataclass(frozen=True)
class SceneIndex:
    """Addresses in the compiled model, looked up by name. Arrays are numpy (static under jit).

    Shapes: F = followers, legs = 4, joints per leg = 3, rotors = 4.
    """

    n_followers: int
    follower_body: np.ndarray  # [F]
    follower_qpos: np.ndarray  # [F] first qpos address of each free joint (pos 3, quat 4)
    follower_qvel: np.ndarray  # [F] first dof address (lin vel 3 world, ang vel 3 body)
    follower_act: np.ndarray  # [F, 4] rotor actuators m1..m4
    follower_geom: np.ndarray  # [F] hull box (visual; its half height is the resting height)
    follower_feet: np.ndarray  # [F, 4] collision spheres under the motors
    follower_rotor_site: np.ndarray  # [F, 4] rotor sites m1..m4 (thrust acts there, along the body z)
    leader_body: int
    leader_qpos: int
    leader_qvel: int
    leg_qpos: np.ndarray  # [4, 3] shoulder, hip, knee
    leg_qvel: np.ndarray  # [4, 3]
    leg_act: np.ndarray  # [4, 3]
    leg_body: np.ndarray  # [4] thigh bodies (their frames hold the shoulder joints)
    foot_geom: np.ndarray  # [4]
    foot_site: np.ndarray  # [4]
    pad_site: np.ndarray  # [2]
    pad_geom: np.ndarray  # [2]
    base_geom: int
    terrain_geom: int
    hfield: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "SceneIndex":
        obj = mujoco.mjtObj
        n = 0
        while mujoco.mj_name2id(model, obj.mjOBJ_BODY, follower_prefix(n) + "crazyflie") >= 0:
            n += 1
        joint = lambda name: _id(model, obj.mjOBJ_JOINT, name)  # noqa: E731
        roots = [joint(follower_prefix(i) + "root") for i in range(n)]
        leg_joints = [[joint(f"leader/leg{k}_{j}") for j in LEG_JOINTS] for k in range(N_LEGS)]
        leader_root = joint("leader/root")
        return cls(
            n_followers=n,
            follower_body=np.array([_id(model, obj.mjOBJ_BODY, follower_prefix(i) + "crazyflie") for i in range(n)]),
            follower_qpos=model.jnt_qposadr[roots],
            follower_qvel=model.jnt_dofadr[roots],
            follower_act=np.array(
                [[_id(model, obj.mjOBJ_ACTUATOR, follower_prefix(i) + r) for r in ROTORS] for i in range(n)]
            ).reshape(n, 4),
            follower_geom=np.array([_id(model, obj.mjOBJ_GEOM, follower_prefix(i) + "hull") for i in range(n)]),
            follower_feet=np.array([[_id(model, obj.mjOBJ_GEOM, f"{follower_prefix(i)}foot{k}") for k in range(1, 5)]
                                    for i in range(n)]).reshape(n, 4),
            follower_rotor_site=np.array([[_id(model, obj.mjOBJ_SITE, follower_prefix(i) + r) for r in ROTORS]
                                          for i in range(n)]).reshape(n, 4),
            leader_body=_id(model, obj.mjOBJ_BODY, "leader/base"),
            leader_qpos=int(model.jnt_qposadr[leader_root]),
            leader_qvel=int(model.jnt_dofadr[leader_root]),
            leg_qpos=model.jnt_qposadr[np.array(leg_joints)],
            leg_qvel=model.jnt_dofadr[np.array(leg_joints)],
            leg_act=np.array([[_id(model, obj.mjOBJ_ACTUATOR, f"leader/leg{k}_{j}") for j in LEG_JOINTS] for k in range(N_LEGS)]),
            leg_body=np.array([_id(model, obj.mjOBJ_BODY, f"leader/leg{k}_thigh") for k in range(N_LEGS)]),
            foot_geom=np.array([_id(model, obj.mjOBJ_GEOM, f"leader/leg{k}_foot") for k in range(N_LEGS)]),
            foot_site=np.array([_id(model, obj.mjOBJ_SITE, f"leader/leg{k}_foot") for k in range(N_LEGS)]),
            pad_site=np.array([_id(model, obj.mjOBJ_SITE, f"leader/pad{p}") for p in range(N_PADS)]),
            pad_geom=np.array([_id(model, obj.mjOBJ_GEOM, f"leader/pad{p}") for p in range(N_PADS)]),
            base_geom=_id(model, obj.mjOBJ_GEOM, "leader/base"),
            terrain_geom=_id(model, obj.mjOBJ_GEOM, "terrain"),
            hfield=_id(model, obj.mjOBJ_HFIELD, "terrain"),
        )
