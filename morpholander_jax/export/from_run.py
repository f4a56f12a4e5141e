"""A run folder's best, latest or chosen checkpoint -> the policy `.npz` of `policy_numpy`.

The checkpoint holds the trainer's full state; the policy is `policy_average` (the moving
average of the trained `params.policy` that training evaluates, `ppo.policy_ema`; in checkpoints
of format < 4, `params.policy`; brax MLP layers `hidden_0..n`) and the normaliser of
obs['state'] [F * 9], pooled over followers by the same `train.networks.pool_stats` that training
uses; a mirrored, anchored, turned or zoomed policy
(`ppo.policy_mirror`, `_anchor`, `_turns`, `_zoom`) is written as the one wider MLP of
`train.networks.branches_as_one_mlp`. best and latest are the best and the newest checkpoint
whose learner restores with the policy and normaliser shapes of the run's config; each one
skipped is named on stderr.
"""
from __future__ import annotations

import json
import pathlib

import numpy as np

from morpholander_jax import policy_numpy
from morpholander_jax.config import ConfigError, from_dict, to_dict
from morpholander_jax.envs.landing import ACTION_LAYOUT, OBS_LAYOUT
from morpholander_jax.train.checkpoint import Checkpoints, Unreadable
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.networks import ACT_PER_FOLLOWER, OBS_PER_FOLLOWER, branches_as_one_mlp, pool_stats

# where a checkpoint's state holds the exported policy's layers; checkpoints of format < 4 have no
# average, and their trained policy is the one they evaluated
POLICY, POLICY_BEFORE_AVERAGE = "policy_average/params", "params/policy/params"


def policy_root(state: dict) -> str:
    """The path of the exported policy's layers in `state` (orbax's nested dicts)."""
    return POLICY if isinstance(state, dict) and "policy_average" in state else POLICY_BEFORE_AVERAGE


def _node(tree, path: str):
    for key in path.split("/"):
        tree = tree.get(key) if isinstance(tree, dict) else None
    return tree


def load_run_config(run: pathlib.Path) -> TrainConfig:
    path = pathlib.Path(run) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run}: no config.json (not a run folder)")
    try:
        return from_dict(TrainConfig, json.loads(path.read_text()))
    except (json.JSONDecodeError, ConfigError, TypeError) as e:
        raise ValueError(f"{path}: unreadable run config ({e})") from None


def policy_layout(cfg: TrainConfig, root: str = POLICY) -> dict:
    """name -> shape of what export reads of a learner of `cfg`: the policy's layers (under
    `root`) and the normaliser of obs['state']."""
    sizes = [OBS_PER_FOLLOWER, *cfg.ppo.policy_hidden, 2 * ACT_PER_FOLLOWER]
    out = {}
    for i, (n_in, n_out) in enumerate(zip(sizes, sizes[1:])):
        out[f"{root}/hidden_{i}/kernel"] = (n_in, n_out)
        out[f"{root}/hidden_{i}/bias"] = (n_out,)
    if cfg.ppo.normalize_observations:
        F = cfg.env.system.n_followers
        out.update({f"normalizer_params/{k}/state": (F * OBS_PER_FOLLOWER,) for k in ("mean", "std")})
    return out


def check_policy_state(state: dict, cfg: TrainConfig) -> None:
    """ValueError naming the first policy or normaliser array of `state` (orbax's nested dicts)
    missing or not of `cfg`'s shape, or a policy layer that `cfg` has not."""
    root = policy_root(state)
    layers = _node(state, root) or {}
    expected = policy_layout(cfg, root)
    extra = sorted(set(layers) - {n.rsplit("/", 2)[1] for n in expected if n.startswith(root)})
    if extra:
        raise ValueError(f"{root}/{extra[0]} is not a layer of the run's config "
                         f"(policy_hidden {list(cfg.ppo.policy_hidden)})")
    for name, shape in expected.items():
        node = _node(state, name)
        if node is None:
            raise ValueError(f"{name} is missing")
        if tuple(np.shape(node)) != shape:
            raise ValueError(f"{name} is {list(np.shape(node))}, the run's config makes {list(shape)}")


def policy_from_state(state: dict, cfg: TrainConfig, source: dict | None = None) -> tuple[dict, dict]:
    """(header, arrays) of `policy_numpy` from a TrainingState as nested dicts (orbax's restore)."""
    layers = _node(state, policy_root(state))
    names = sorted(layers, key=lambda k: int(k.rsplit("_", 1)[1]))
    F = cfg.env.system.n_followers
    if cfg.ppo.normalize_observations:
        norm = state["normalizer_params"]
        mean, std = pool_stats(np.asarray(norm["mean"]["state"]), np.asarray(norm["std"]["state"]), F)
    else:
        mean, std = np.zeros(OBS_PER_FOLLOWER), np.ones(OBS_PER_FOLLOWER)
    mlp = [(np.asarray(layers[n]["kernel"]), np.asarray(layers[n]["bias"])) for n in names]
    mlp = branches_as_one_mlp(mlp, np.asarray(mean, np.float64), np.asarray(std, np.float64),
                              cfg.ppo.policy_mirror, cfg.ppo.policy_anchor, cfg.ppo.policy_turns,
                              cfg.ppo.policy_symmetry_weight, cfg.ppo.policy_zoom)  # a plain MLP as it is
    arrays = {}
    for i, (w, b) in enumerate(mlp):
        arrays[f"layer{i}_kernel"], arrays[f"layer{i}_bias"] = w, b
    arrays.update(obs_mean=mean, obs_std=std)
    header = {
        "activation": "swish",
        "n_layers": len(names),
        "mirror": cfg.ppo.policy_mirror,  # the layers are the mirrored / anchored policy written as one MLP
        "anchor": cfg.ppo.policy_anchor,
        "turns": cfg.ppo.policy_turns,
        "symmetry_weight": cfg.ppo.policy_symmetry_weight,
        "zoom": cfg.ppo.policy_zoom,
        "obs_layout": list(OBS_LAYOUT),
        "action_layout": list(ACTION_LAYOUT),
        "action_max": float(cfg.env.task.action_max),
        "policy_hz": cfg.env.task.policy_hz,
        "output": "tanh(location) * action_max, location = first 3 outputs of the last layer",
        "source": source or {},
        "env_config": to_dict(cfg.env),
    }
    return header, arrays


def _env_steps(state: dict) -> int:
    steps = state["env_steps"]
    if isinstance(steps, dict):  # brax keeps a 64-bit count as two uint32 halves
        return int(np.asarray(steps["hi"])) * 2 ** 32 + int(np.asarray(steps["lo"]))
    return int(np.asarray(steps))


def run_policy(run: pathlib.Path, checkpoint="best") -> policy_numpy.NumpyPolicy:
    """The policy of the run's checkpoint `checkpoint` ('best', 'latest' or an env step), checked,
    in memory; its header's source says which checkpoint and why."""
    run = pathlib.Path(run)
    cfg = load_run_config(run)
    if not (run / "checkpoints").is_dir():
        raise FileNotFoundError(f"{run}: no checkpoints/ folder")
    ckpts = Checkpoints(run / "checkpoints", read_only=True)

    def load(step: int) -> dict:
        ckpts.meta(step)  # a cut checkpoint fails here, before its arrays are read
        state = ckpts.restore(step)
        try:
            check_policy_state(state, cfg)
        except ValueError as exc:
            raise Unreadable(f"checkpoint {ckpts.path(step)} is not this run's: {exc}") from None
        return state

    try:
        step, how, state = ckpts.pick(checkpoint, load)
    finally:
        ckpts.close()
    header, arrays = policy_from_state(state, cfg, {"run": str(run), "checkpoint": step, "selected": how,
                                                    "env_steps": _env_steps(state)})
    header = dict(header, format=policy_numpy.FORMAT, version=policy_numpy.VERSION)
    return policy_numpy.NumpyPolicy(header, {k: np.asarray(v, np.float32) for k, v in arrays.items()})


def policy_arrays(policy: policy_numpy.NumpyPolicy) -> dict:
    """The arrays of the file format, back from a loaded policy."""
    arrays = {"obs_mean": policy.mean, "obs_std": policy.std}
    for i, (w, b) in enumerate(policy.layers):
        arrays[f"layer{i}_kernel"], arrays[f"layer{i}_bias"] = w, b
    return arrays


def export_run(run: pathlib.Path, out: pathlib.Path, checkpoint="best", onnx_out: pathlib.Path | None = None,
               c_out: pathlib.Path | None = None) -> dict:
    """Write the run's policy (`checkpoint` as in `run_policy`) to `out` (.npz) and, if asked,
    `onnx_out` and `c_out` (.c, with its .h beside it); returns the header. Every file is generated
    and checked before any is written, and each is written atomically."""
    policy = run_policy(run, checkpoint)
    model = sources = None
    if onnx_out is not None:
        from morpholander_jax.export.onnx_graph import build_model
        model = build_model(policy)
    if c_out is not None:
        from morpholander_jax.export.c_source import c_paths, c_sources
        c_out, h_out = c_paths(c_out)
        sources = c_sources(policy, h_out.name)
    policy_numpy.save(out, policy.header, policy_arrays(policy))
    if model is not None:
        from morpholander_jax.export.onnx_graph import write_model
        write_model(model, onnx_out)
    if sources is not None:
        from morpholander_jax.export.c_source import write_c
        write_c(*sources, c_out, h_out)
    return policy.header
