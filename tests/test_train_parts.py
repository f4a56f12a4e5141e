"""Training pieces without a training run: jax compatibility, the shared team policy, the
curriculum plan, config round trips and the CLI's bad-input errors."""
import json
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training.acme import running_statistics

from morpholander_jax.config import ConfigError, from_dict, override, to_dict, validate
from morpholander_jax.train import compat
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.networks import make_team_networks, pooled_normalizer
from morpholander_jax.train.run import plan


def test_device_put_replicated_matches_jax():
    tree = {"a": jnp.arange(6.0).reshape(2, 3), "b": (jnp.int32(4),)}
    ours = compat.device_put_replicated(tree, jax.local_devices())
    n = jax.local_device_count()
    assert ours["a"].shape == (n, 2, 3) and ours["b"][0].shape == (n,)
    if hasattr(jax, "device_put_replicated"):
        ref = jax.device_put_replicated(tree, jax.local_devices())
        for x, y in zip(jax.tree.leaves(ours), jax.tree.leaves(ref)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # works under pmap like the original, and is laid out as brax's pmap returns its outputs
    out = jax.pmap(lambda t: t["a"].sum())(ours)
    np.testing.assert_allclose(np.asarray(out), 15.0)
    same = jax.pmap(lambda t: t, axis_name=compat.AXIS)(ours)
    assert all(x.sharding == y.sharding for x, y in zip(jax.tree.leaves(ours), jax.tree.leaves(same)))


def test_install_only_where_missing():
    present = types.SimpleNamespace(device_put_replicated=len)
    assert compat.install(present) is False and present.device_put_replicated is len
    missing = types.SimpleNamespace()
    assert compat.install(missing) is True and missing.device_put_replicated is compat.device_put_replicated
    assert hasattr(jax, "device_put_replicated")  # installed on jax >= 0.10 by train.run, native before


def _networks(F=2):
    obs_size = {"state": (F * 9,), "privileged_state": (F * 15 + 2,)}
    return make_team_networks(F, (16, 16), (16,))(obs_size, F * 3, running_statistics.normalize), obs_size


def test_policy_is_shared_across_followers():
    net, obs_size = _networks(2)
    params = net.policy_network.init(jax.random.PRNGKey(0))
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    a, b = jax.random.normal(jax.random.PRNGKey(1), (2, 9))
    obs = lambda x, y: {"state": jnp.concatenate([x, y])[None], "privileged_state": jnp.zeros((1, 32))}  # noqa: E731
    out_ab = net.policy_network.apply(stats, params, obs(a, b))[0]
    out_ba = net.policy_network.apply(stats, params, obs(b, a))[0]
    loc_ab, loc_ba = out_ab[:6].reshape(2, 3), out_ba[:6].reshape(2, 3)
    np.testing.assert_allclose(loc_ab[0], loc_ba[1], rtol=1e-6)
    np.testing.assert_allclose(loc_ab[1], loc_ba[0], rtol=1e-6)
    np.testing.assert_allclose(out_ab[6:].reshape(2, 3)[0], out_ba[6:].reshape(2, 3)[1], rtol=1e-6)
    # one follower's output does not depend on the other's observation
    out_ac = net.policy_network.apply(stats, params, obs(a, 3 * b))[0]
    np.testing.assert_allclose(out_ab[:3], out_ac[:3], rtol=1e-6)


def test_pooled_normalizer_by_hand():
    _, obs_size = _networks(2)
    stats = running_statistics.init_state({k: jax.ShapeDtypeStruct(v, jnp.float32) for k, v in obs_size.items()})
    mean = jnp.concatenate([jnp.full(9, 1.0), jnp.full(9, 3.0)])
    std = jnp.concatenate([jnp.full(9, 1.0), jnp.full(9, 2.0)])
    stats = stats.replace(mean=dict(stats.mean, state=mean), std=dict(stats.std, state=std))
    pooled = pooled_normalizer(stats, 2)
    np.testing.assert_allclose(pooled.mean, 2.0)  # (1 + 3) / 2
    np.testing.assert_allclose(pooled.std, np.sqrt((1 + 4) / 2 + 1.0), rtol=1e-6)  # + spread of the means


def test_plan_splits_epochs_and_steps():
    cfg = override(TrainConfig(), ["ppo.num_timesteps=100000", "ppo.num_evals=6", "curriculum.hold_fraction=0.2",
                                   "ppo.batch_size=64", "ppo.num_minibatches=4", "ppo.unroll_length=20",
                                   "ppo.num_envs=64"])
    stages = plan(cfg)
    assert [s.name for s in stages] == ["hold", "land"] and [s.epochs for s in stages] == [1, 4]
    per = 64 * 4 * 20
    assert stages[0].steps_per_epoch == -(-20000 // per) and stages[1].steps_per_epoch == -(-80000 // (4 * per))
    assert sum(s.env_steps(cfg) for s in stages) >= 100000
    only = plan(override(cfg, ["curriculum.hold_fraction=0"]))
    assert [s.name for s in only] == ["land"] and only[0].epochs == 5


def test_config_json_round_trip():
    cfg = override(TrainConfig(), ["env.task.scenario=uneven", "ppo.policy_hidden=(32, 32, 32)", "seed=7"])
    back = from_dict(TrainConfig, json.loads(json.dumps(to_dict(cfg))))
    assert back == cfg
    with pytest.raises(ConfigError, match="unknown config keys"):
        from_dict(TrainConfig, {"nope": 1})


@pytest.mark.parametrize("item, message", [
    ("ppo.nope=1", "unknown config key 'ppo.nope'"),
    ("ppo.num_envs=-4", "ppo.num_envs: must be > 0"),
    ("ppo.num_envs=48", "ppo.batch_size: batch_size \\* num_minibatches = 256 must be a multiple of num_envs = 48"),
    ("env.task.scenario=moon", "env.task.scenario: must be one of"),
    ("env.task.policy_hz=7", "env.task.policy_hz: must divide"),
])
def test_bad_config_is_rejected(item, message):
    with pytest.raises(ConfigError, match=message):
        validate(override(TrainConfig(), [item]))


@pytest.mark.parametrize("args, message", [
    (["--set", "ppo.num_envs=48"], "must be a multiple of num_envs"),
    (["--set", "env.task.scenario=moon"], "env.task.scenario"),
    (["--config", "experiments/none.py"], "no such file"),
    (["--resume", "runs/does-not-exist"], "no config.json"),
])
def test_cli_train_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "run"
    extra = [] if "--resume" in args else ["--out", str(out)]
    proc = subprocess.run([sys.executable, "-m", "morpholander_jax", "train", *args, *extra],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("morpholander_jax train: error:") and message in last
    assert not out.exists()
