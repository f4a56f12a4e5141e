"""Export: run -> npz -> numpy policy, parity with brax's JAX policy, with ONNX and with C, bad files."""
import json
import os
import pathlib
import stat
import subprocess
import sys

import flax
import jax
import numpy as np
import pytest

from morpholander_jax import policy_numpy
from morpholander_jax.cli import main
from morpholander_jax.evaluate.rollout import architecture, policy_apply, policy_params
from morpholander_jax.export import export_run
from morpholander_jax.export.from_run import check_policy_state, policy_from_state
from morpholander_jax.policy_numpy import NumpyPolicy, PolicyFileError
from c_harness import needs_cc, policy_exe, run_policy
from policy_fixtures import F, fake_run, linear_policy

from brax.training.agents.ppo.networks import make_inference_fn

ROOT = pathlib.Path(__file__).parent.parent


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    cfg, state, nets = fake_run(run)
    out = run / "policy.npz"
    export_run(run, out, onnx_out=run / "policy.onnx", c_out=run / "policy.c")
    return run, cfg, state, nets, out


def _obs(n=64, seed=1):
    return np.random.default_rng(seed).normal(0.0, 2.0, (n, F * 9)).astype(np.float32)


def test_numpy_matches_brax_deterministic_policy(exported):
    run, cfg, state, nets, out = exported
    policy = NumpyPolicy.load(out)
    obs = _obs()
    act = make_inference_fn(nets)((state.normalizer_params, state.policy_average), deterministic=True)
    ref = np.asarray(act({"state": obs, "privileged_state": np.zeros((len(obs), F * 15 + 2), np.float32)},
                         jax.random.PRNGKey(0))[0]) * cfg.env.task.action_max
    mine = policy.act(obs.reshape(-1, F, 9)).reshape(len(obs), F * 3)
    assert np.max(np.abs(mine - ref)) < 1e-5
    assert np.std(ref) > 0.05  # the check is not between two constant outputs
    one = policy.act(obs[0, :9])  # a single follower
    assert one.shape == (3,) and np.allclose(one, mine[0, :3], atol=1e-12)


def test_a_checkpoint_without_a_moving_average_exports_its_trained_policy(exported):
    """Checkpoints of format < 4 hold no policy_average: their trained policy is what they evaluated."""
    _, cfg, state, _, _ = exported
    old = flax.serialization.to_state_dict(jax.device_get(state))
    del old["policy_average"]
    check_policy_state(old, cfg)
    _, arrays = policy_from_state(old, cfg)
    trained = np.asarray(state.params.policy["params"]["hidden_1"]["kernel"], np.float32)
    assert np.array_equal(arrays["layer1_kernel"].astype(np.float32), trained)
    _, arrays = policy_from_state(flax.serialization.to_state_dict(jax.device_get(state)), cfg)
    assert not np.allclose(arrays["layer1_kernel"], trained)
    del old["params"]["policy"]["params"]["hidden_2"]
    with pytest.raises(ValueError, match="params/policy/params/hidden_2/kernel is missing"):
        check_policy_state(old, cfg)


def test_header_records_source_and_layout(exported):
    run, cfg, state, nets, out = exported
    h = NumpyPolicy.load(out).header
    assert h["source"]["env_steps"] == 12345 and h["source"]["checkpoint"] == 12345
    assert h["obs_layout"][:3] == ["dx", "dy", "dz"] and h["action_layout"] == ["vx", "vy", "vz"]
    assert h["env_config"]["task"]["scenario"] == cfg.env.task.scenario


def test_eval_jax_policy_matches_numpy(exported):
    policy = NumpyPolicy.load(exported[4])
    obs = _obs(16, seed=2)
    mine = np.asarray(policy_apply(architecture(policy), F, env_action_max=0.5)(policy_params(policy), obs))
    assert np.max(np.abs(mine * 0.5 - policy.act(obs.reshape(-1, F, 9)).reshape(16, -1))) < 1e-5


def test_onnx_matches_numpy(exported):
    ort = pytest.importorskip("onnxruntime")
    run, _, _, _, out = exported
    sess = ort.InferenceSession(str(run / "policy.onnx"))
    obs = _obs(32, seed=3).reshape(-1, 9)
    got = sess.run(None, {"obs": obs})[0]
    assert got.shape == (len(obs), 3)
    assert np.max(np.abs(got - NumpyPolicy.load(out).act(obs))) < 1e-5


@needs_cc
def test_exported_c_matches_numpy(exported):
    """The run's policy.c and policy.h, compiled with cc -std=c99 -Wall -Wextra -Werror -O2."""
    run, _, _, _, out = exported
    assert '#include "policy.h"' in (run / "policy.c").read_text()
    obs = _obs(32, seed=4).reshape(-1, 9)
    policy = NumpyPolicy.load(out)
    got = run_policy(policy_exe(run / "policy.c"), obs)
    assert np.max(np.abs(got - policy.act(obs))) <= 1e-5 and np.std(got) > 0.05


def test_policy_numpy_imports_no_jax():
    code = "import sys, morpholander_jax.policy_numpy; sys.exit(1 if 'jax' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def _rewrite(src: pathlib.Path, dst: pathlib.Path, header_change=None, array_change=None):
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(arrays.pop("header").tobytes())
    if header_change:
        header.update(header_change)
    if array_change:
        arrays.update(array_change)
    np.savez(dst, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)


def test_bad_files_say_what_is_wrong(exported, tmp_path):
    out = exported[4]
    data = out.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyFileError, match="truncated or corrupt"):
        NumpyPolicy.load(tmp_path / "cut.npz")
    _rewrite(out, tmp_path / "v9.npz", header_change={"version": 9})
    with pytest.raises(PolicyFileError, match="version 9"):
        NumpyPolicy.load(tmp_path / "v9.npz")
    _rewrite(out, tmp_path / "shape.npz", array_change={"layer0_kernel": np.zeros((8, 64), np.float32)})
    with pytest.raises(PolicyFileError, match="layer0 has kernel"):
        NumpyPolicy.load(tmp_path / "shape.npz")
    with pytest.raises(PolicyFileError, match="no such file"):
        NumpyPolicy.load(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="must end in 9"):
        NumpyPolicy.load(out).act(np.zeros(18))


def test_failed_export_overwrites_nothing(exported, tmp_path):
    run, _, _, _, out = exported
    target = tmp_path / "keep.npz"
    for suffix in (".npz", ".c", ".h"):
        target.with_suffix(suffix).write_bytes(b"previous")
    (tmp_path / "empty_run").mkdir()
    (tmp_path / "empty_run" / "config.json").write_text((run / "config.json").read_text())
    assert main(["export", "--run", str(tmp_path / "empty_run"), "--out", str(target)]) == 2
    with pytest.raises(ValueError):
        policy_numpy.save(target, NumpyPolicy.load(out).header,
                          {"obs_mean": np.full(9, np.nan), "obs_std": np.ones(9)})
    with pytest.raises(ValueError, match="C header name"):  # the C fails to generate: the npz is not written either
        export_run(run, target, c_out=tmp_path / 'bad".c')
    assert all(target.with_suffix(s).read_bytes() == b"previous" for s in (".npz", ".c", ".h"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty_run", "keep.c", "keep.h", "keep.npz"]  # no temporary left


def test_cli_export_writes_npz_onnx_and_c(exported, tmp_path, capsys):
    run = exported[0]
    assert main(["export", "--run", str(run), "--out", str(tmp_path / "p.npz")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.c", "p.h", "p.npz", "p.onnx"]
    assert '#include "p.h"' in (tmp_path / "p.c").read_text()
    said = capsys.readouterr().out
    assert all(str(tmp_path / f"p{s}") in said for s in (".npz", ".onnx", ".c", ".h"))
    assert main(["export", "--run", str(run), "--out", str(tmp_path / "q.npz"), "--no-c", "--no-onnx"]) == 0
    assert not any((tmp_path / f"q{s}").exists() for s in (".c", ".h", ".onnx")) and (tmp_path / "q.npz").is_file()
    assert main(["export", "--run", str(tmp_path / "nowhere")]) == 2
    assert "no config.json" in capsys.readouterr().err


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_exported_files_get_the_umask_mode(exported, tmp_path, umask, mode):
    """Like every other output: 0666 less the umask, not a temporary file's private 0600."""
    old = os.umask(umask)
    try:
        assert main(["export", "--run", str(exported[0]), "--out", str(tmp_path / "p.npz")]) == 0
        (tmp_path / "log.txt").write_text("an ordinary output")
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
    assert modes == {"p.npz": mode, "p.onnx": mode, "p.c": mode, "p.h": mode, "log.txt": mode}


def test_cflib_example_offline(tmp_path):
    sys.path.insert(0, str(ROOT / "examples"))
    import cflib_fly

    policy = linear_policy(tmp_path / "lin.npz", gain=2.0, action_max=0.5)
    drone, rec = cflib_fly.PointMass([1.0, 0.3, 0.05]), cflib_fly.Recorder()
    pad = np.array([0.0, 0.0, 0.15])
    obs = cflib_fly.fly(policy, rec, lambda: drone.pos.copy(), lambda: pad, 6.0, advance=drone.advance)
    assert len(rec.setpoints) == 300 and rec.stopped
    sp = np.array(rec.setpoints)
    assert np.allclose(sp[:, :3], policy.act(np.array(obs))) and np.all(sp[:, 3] == 0.0)
    assert np.max(np.abs(sp[:, :3])) <= 0.5
    assert np.allclose(obs[0][:3], pad - [1.0, 0.3, 0.05])
    assert np.linalg.norm(drone.pos - pad) < 0.01  # the guidance law brings the point mass to the pad
    assert cflib_fly.main(["--policy", str(tmp_path / "lin.npz"), "--seconds", "1"]) == 0
