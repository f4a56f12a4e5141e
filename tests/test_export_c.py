"""The C export and the Crazyflie app, compiled with this machine's `cc`: policy.c against
policy_numpy (random and recorded Delta s, every activation, non-finite input), its float
literals and sizes, and the app's Delta s and per-tick logic against the landing env on states
recorded from a short rollout (the module's one JAX compile)."""
import os
import pathlib
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from c_harness import (CC, CFLAGS, delta_s_exe, follower_exe, needs_cc, packet_event, policy_exe, run_delta_s,
                       run_follower, run_policy, tick_event, write_policy_c)
from morpholander_jax.envs.landing import ACTION_LAYOUT, OBS_LAYOUT
from morpholander_jax.export import c_source
from morpholander_jax.policy_numpy import FORMAT, VERSION, NumpyPolicy

ROOT = pathlib.Path(__file__).parent.parent
pytestmark = needs_cc
W, STEPS = 3, 40  # recorded worlds (2 followers each) and env steps after the reset


def random_policy(activation="swish", sizes=(9, 64, 64, 6), seed=0, gain=1.5, action_max=1.0) -> NumpyPolicy:
    """A policy file's contents with He-like random layers scaled by `gain` (outputs spread over
    tanh's range, some saturated) and a non-trivial normaliser."""
    rng = np.random.default_rng(seed)
    arrays = {"obs_mean": rng.normal(0.0, 0.3, 9), "obs_std": rng.uniform(0.2, 3.0, 9)}
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        arrays[f"layer{i}_kernel"] = rng.normal(0.0, gain / np.sqrt(n_in), (n_in, n_out))
        arrays[f"layer{i}_bias"] = rng.normal(0.0, 0.1, n_out)
    header = {"format": FORMAT, "version": VERSION, "activation": activation, "n_layers": len(sizes) - 1,
              "obs_layout": list(OBS_LAYOUT), "action_layout": list(ACTION_LAYOUT), "action_max": action_max,
              "policy_hz": 50, "source": {"test": f"random {activation}"}}
    return NumpyPolicy(header, {k: v.astype(np.float32) for k, v in arrays.items()})


def random_delta_s(policy: NumpyPolicy, n: int, seed: int = 1) -> np.ndarray:
    """[n, 9] around the normaliser's mean, 2 std wide, float32."""
    z = np.random.default_rng(seed).normal(0.0, 2.0, (n, 9))
    return (policy.mean + policy.std * z).astype(np.float32)


@pytest.fixture(scope="module")
def recorded():
    """A rollout of the landing env (relocated: the leader glides from 0.2 s, the target drops from
    the hover point at 0.7 s) under a noisy guidance law: per step [STEPS + 1, W, F, .] the
    target (landing point), own position and velocity, the noiseless Delta s and the observed one."""
    import jax
    import jax.numpy as jnp

    from morpholander_jax.envs import EnvConfig, LandingEnv, TaskConfig

    cfg = EnvConfig(task=TaskConfig(scenario="relocated", relocate_at=0.2, relocate_s=0.4, descend_after=0.1))
    env = LandingEnv(cfg)
    F = env.n_followers

    def record(state):
        s = env.team.sensors(state.pipeline_state.data)
        return {"target": state.info["prev_target"], "pos": s.pos, "vel": state.info["prev_vel"],
                "true_delta": state.obs["privileged_state"][:F * 9].reshape(F, 9),
                "obs": state.obs["state"].reshape(F, 9)}

    @jax.jit
    def rollout(keys, step_keys):
        state = jax.vmap(env.reset)(keys)

        def body(state, key):
            pos = state.obs["state"].reshape(W, F, 9)[..., :3]
            action = jnp.clip(1.5 * pos + 0.5 * jax.random.normal(key, pos.shape), -1.0, 1.0)
            state = jax.vmap(env.step)(state, action.reshape(W, F * 3))
            return state, jax.vmap(record)(state)

        first = jax.vmap(record)(state)
        _, rest = jax.lax.scan(body, state, step_keys)
        return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)

    rec = rollout(jax.random.split(jax.random.PRNGKey(0), W), jax.random.split(jax.random.PRNGKey(5), STEPS))
    rec = {k: np.asarray(v) for k, v in rec.items()}
    rec["hz"] = cfg.task.policy_hz
    return rec


@pytest.fixture(scope="module")
def swish(tmp_path_factory):
    """The trainer's architecture (9-64-64-6, swish) as policy.c / policy.h, compiled."""
    folder = tmp_path_factory.mktemp("swish")
    policy = random_policy()
    c_path, _ = write_policy_c(policy, folder / "policy.c")
    return policy, c_path, policy_exe(c_path)


def test_c_policy_matches_numpy_on_random_and_recorded_delta_s(swish, recorded):
    policy, _, exe = swish
    obs = random_delta_s(policy, 1000)
    picked = np.random.default_rng(2).choice(recorded["obs"].reshape(-1, 9).shape[0], 100, replace=False)
    replay = recorded["obs"].reshape(-1, 9)[picked]
    for x in (obs, replay):
        ref = policy.act(x)
        assert np.max(np.abs(run_policy(exe, x) - ref)) <= 1e-5
    ref = policy.act(obs)
    assert np.std(ref) > 0.3 and 0.05 < np.mean(np.abs(ref) > 0.99) < 0.6  # spread out, some saturated


@pytest.mark.parametrize("activation, sizes, action_max", [
    ("tanh", (9, 32, 6), 1.0),
    ("relu", (9, 48, 32, 16, 6), 0.5),
    ("swish", (9, 6), 2.0),  # no hidden layer: the activation is never applied
    ("swish", (9, 8, 70, 6), 1.0),  # a hidden layer wider than any other
])
def test_c_policy_matches_numpy_for_each_activation_and_shape(tmp_path, activation, sizes, action_max):
    policy = random_policy(activation, sizes, seed=len(sizes), action_max=action_max)
    c_path, _ = write_policy_c(policy, tmp_path / "policy.c")
    obs = random_delta_s(policy, 500, seed=3)
    got, ref = run_policy(policy_exe(c_path), obs), policy.act(obs)
    assert np.max(np.abs(got - ref)) <= 1e-5 * action_max
    assert np.max(np.abs(got)) <= action_max and np.std(ref) > 0.1 * action_max


def test_a_wrong_activation_fails_the_comparison(tmp_path):
    """The tolerance discriminates: the same weights with tanh where swish belongs differ."""
    policy = random_policy()
    c, h = c_source.c_sources(policy)
    wrong = c.replace(c_source._ACTIVATIONS["swish"], c_source._ACTIVATIONS["tanh"])
    assert wrong != c
    (tmp_path / "policy.c").write_text(wrong)
    (tmp_path / "policy.h").write_text(h)
    obs = random_delta_s(policy, 200)
    assert np.max(np.abs(run_policy(policy_exe(tmp_path / "policy.c"), obs) - policy.act(obs))) > 1e-2


def test_non_finite_input_gives_a_zero_setpoint(swish):
    policy, _, exe = swish
    base = random_delta_s(policy, 1)[0]
    rows = []
    for i in range(9):
        for bad in (np.nan, np.inf, -np.inf):
            row = base.copy()
            row[i] = bad
            rows.append(row)
    out = run_policy(exe, np.array(rows))
    assert np.all(out == 0.0)
    assert np.all(np.isnan(policy.act(np.array(rows[:1]))))  # where numpy gives NaN
    huge = run_policy(exe, np.full((2, 9), 3e38, np.float32) * np.array([[1.0], [-1.0]], np.float32))
    assert np.all(np.isfinite(huge)) and np.all(np.abs(huge) <= 1.0)  # an overflow inside: never NaN
    assert np.any(run_policy(exe, base[None]) != 0.0)  # the same input, finite: not a hover


def test_c_literals_read_back_the_float32_weights(swish):
    policy, c_path, _ = swish
    text = c_path.read_text()

    def array(name):
        body = re.search(r"static const float %s\[(\d+)\] = \{(.*?)\};" % name, text, re.DOTALL)
        values = np.array([float(v.strip().rstrip("f")) for v in body.group(2).replace("\n", " ").split(",")], np.float32)
        assert len(values) == int(body.group(1))
        return values

    np.testing.assert_array_equal(array("obs_mean"), policy.mean.astype(np.float32))
    np.testing.assert_array_equal(array("obs_std"), policy.std.astype(np.float32))
    (w0, b0), (w1, b1), (w2, b2) = policy.layers
    np.testing.assert_array_equal(array("kernel0"), w0.astype(np.float32).reshape(-1))
    np.testing.assert_array_equal(array("bias1"), b1.astype(np.float32))
    np.testing.assert_array_equal(array("kernel2"), w2[:, :3].astype(np.float32).reshape(-1))  # locations only
    np.testing.assert_array_equal(array("bias2"), b2[:3].astype(np.float32))
    for v in (-0.0, 3.0, 1e-45, 3.4028235e38, 0.1):
        assert np.float32(float(c_source._float(v).rstrip("f"))) == np.float32(v)
    assert c_source._float(3.0) == "3.0f" and c_source._float(1e-5) == "9.99999975e-06f"


def test_sizes_and_flops(swish, tmp_path):
    """9-64-64-6 keeps 9 + 9 + 9 * 64 + 64 + 64 * 64 + 64 + 64 * 3 + 3 floats; its object's
    read-only data is those weights and nothing much more."""
    policy, c_path, _ = swish
    assert c_source.weight_count(policy) == 5013
    assert c_source.flops(policy) == {"multiply_adds": 4864, "activations": 128, "total": 9880}
    obj = tmp_path / "policy.o"
    subprocess.run([CC, *CFLAGS, "-c", str(c_path), "-o", str(obj)], check=True, timeout=120)
    size = subprocess.run(["size", "-A", str(obj)], capture_output=True, text=True, timeout=60)
    if size.returncode != 0:
        pytest.skip(f"size -A failed: {size.stderr.strip()}")
    rodata = sum(int(line.split()[1]) for line in size.stdout.splitlines() if line.startswith(".rodata"))
    assert 4 * 5013 <= rodata <= 4 * 5013 + 256
    header = c_path.with_suffix(".h").read_text()
    assert "#define MORPHOLANDER_POLICY_HZ 50" in header and "20052 bytes of flash" in header


def test_c_sources_refuse_a_header_name_that_breaks_the_include():
    with pytest.raises(ValueError, match="must end in .h"):
        c_source.c_sources(random_policy(), 'evil".h')
    with pytest.raises(ValueError, match="must end in .c"):
        c_source.c_paths("policy.txt")


def test_app_delta_s_matches_the_env_on_recorded_states(recorded, tmp_path):
    """The app's delta_s.c, fed the env's target, own position and velocity step by step from the
    reset on, gives the env's noiseless Delta s (same float32 operations; XLA may round a
    division differently by an ulp, which the finite differences scale by 1/dt)."""
    exe = delta_s_exe(tmp_path)
    T, _, F = recorded["target"].shape[:3]
    restart = (np.arange(T) == 0).astype(np.float32)
    errors = []
    for w in range(W):
        for f in range(F):
            got = run_delta_s(exe, restart, *(recorded[k][:, w, f] for k in ("target", "pos", "vel")), recorded["hz"])
            ref = recorded["true_delta"][:, w, f]
            errors.append(np.abs(got - ref) / (np.repeat([1e-6, 1e-5, 1e-3], 3) + 1e-6 * np.abs(ref)))
    assert np.max(errors) <= 1.0
    ref = recorded["true_delta"]
    assert np.abs(ref[..., 3:6]).max() > 1.0 and np.abs(ref[..., 6:]).max() > 10.0  # the target moved and jumped
    assert np.all(ref[0, ..., 3:] == 0.0)  # the reset: no motion history
    # a restart in flight (the followers start at rest, so the reset alone cannot tell) is a reset
    target, pos, vel = (recorded[k][:, 0, 0] for k in ("target", "pos", "vel"))
    k = int(np.argmax(np.linalg.norm(vel, axis=-1)))
    assert np.linalg.norm(vel[k]) > 0.1
    got = run_delta_s(exe, np.arange(T) == k, target, pos, vel, recorded["hz"])[k]
    np.testing.assert_array_equal(got, np.concatenate([target[k] - pos[k], -vel[k], np.zeros(3)]).astype(np.float32))


def _load_send_pad():
    sys.path.insert(0, str(ROOT / "examples" / "crazyflie_app" / "tools"))
    import send_pad
    return send_pad


def test_app_follower_flies_the_env_delta_s_and_times_out(recorded, tmp_path):
    """follower.c with packets from tools/send_pad.py: on the recorded states its set-points are
    the numpy policy's of the env's Delta s; stale pad packets give a hover, a long gap a landing,
    PAD_STOP one hand-back; a packet of another size or command changes nothing."""
    send_pad = _load_send_pad()
    folder = tmp_path / "app"
    folder.mkdir()
    policy = random_policy(seed=4)
    write_policy_c(policy, folder / "policy.c")
    exe = follower_exe(folder / "policy.c", folder)
    w, f = 1, 0
    target, pos, vel = (recorded[k][:, w, f] for k in ("target", "pos", "vel"))
    T = len(target)
    k = int(np.argmax(np.linalg.norm(vel, axis=-1)))  # a state in flight, for the second approach
    events = [tick_event(0, pos[0], vel[0])]  # before any packet: idle
    for t in range(T):
        events.append(packet_event(20 * t + 5, send_pad.pad_packet(send_pad.PAD_FOLLOW, target[t])))
        events.append(tick_event(20 * t + 10, pos[t], vel[t]))
    end = 20 * (T - 1) + 10
    events += [packet_event(end + 1, b"\x01" * 12), packet_event(end + 2, bytes([7]) + bytes(12)),
               tick_event(end + 20, pos[-1], vel[-1]),  # still fresh: flies on
               tick_event(end + 200, pos[-1], vel[-1]),  # 195 ms since the last pad packet: hover
               tick_event(end + 1100, pos[-1], vel[-1]),  # past the give-up: land
               tick_event(end + 1120, pos[-1], vel[-1]),  # then idle
               packet_event(end + 1130, send_pad.pad_packet(send_pad.PAD_FOLLOW, target[k])),
               tick_event(end + 1140, pos[k], vel[k]),
               packet_event(end + 1150, send_pad.pad_packet(send_pad.PAD_STOP)),
               tick_event(end + 1160, pos[k], vel[k]), tick_event(end + 1180, pos[k], vel[k])]
    action, sp = run_follower(exe, events)
    IDLE, FLY, HOVER, HAND_BACK, LAND = range(5)
    assert action[0] == IDLE
    assert np.all(action[1:T + 1] == FLY)
    assert np.max(np.abs(sp[1:T + 1] - policy.act(recorded["true_delta"][:, w, f]))) <= 1e-5
    assert action[T + 1:].tolist() == [FLY, HOVER, LAND, IDLE, FLY, HAND_BACK, IDLE]
    assert np.all(sp[T + 2] == 0.0)
    # a new approach after the landing starts without motion history, as the env's reset
    assert np.linalg.norm(vel[k]) > 0.1
    np.testing.assert_allclose(sp[T + 5], policy.act(np.concatenate([target[k] - pos[k], -vel[k], np.zeros(3)])), atol=1e-5)


def test_send_pad_streams_follow_then_stop():
    send_pad = _load_send_pad()
    sent = []
    n = send_pad.stream(sent.append, lambda: (1.0, -2.0, 0.5), seconds=0.1, sleep=lambda s: None)
    assert n == 5 and len(sent) == 6 and all(len(p) == send_pad.PACKET_SIZE == 13 for p in sent)
    assert sent[0] == b"\x01" + np.array([1.0, -2.0, 0.5], "<f4").tobytes() and sent[-1][0] == send_pad.PAD_STOP
    assert send_pad.main(["--pad", "0", "0", "0.162"]) == 0


def test_policy_benchmark_builds_and_runs(swish, tmp_path):
    """tools/bench_policy.c, as the docs build it."""
    _, c_path, _ = swish
    exe = tmp_path / "bench_policy"
    subprocess.run([CC, *CFLAGS, "-I", str(c_path.parent), str(ROOT / "examples/crazyflie_app/tools/bench_policy.c"),
                    str(c_path), "-lm", "-o", str(exe)], check=True, timeout=120)
    out = subprocess.run([str(exe), "1000", "2"], capture_output=True, text=True, check=True, timeout=60).stdout
    assert re.search(r"min [0-9.]+ ns per call over 2 runs of 1000 calls", out)


def test_app_sources_compile_with_the_firmware_warnings(swish, tmp_path):
    """The firmware builds with -Os -Werror and kbuild's -Wall -Wmissing-braces -Wdouble-promotion
    (gnu11): the app's firmware-free files and the exported policy pass those too."""
    _, c_path, _ = swish
    app = ROOT / "examples" / "crazyflie_app" / "src"
    for source in (app / "follower.c", app / "delta_s.c", c_path):
        subprocess.run([CC, "-std=gnu11", "-Os", "-Werror", "-Wall", "-Wextra", "-Wmissing-braces", "-Wdouble-promotion",
                        "-Wconversion", f"-I{c_path.parent}", f"-I{app}", "-c", str(source), "-o", str(tmp_path / "x.o")],
                       check=True, timeout=120)


def test_app_makefile_copies_the_policy_before_the_firmware_build(swish, tmp_path):
    """The Makefile against a stand-in for the firmware's tools/make/oot.mk (the firmware is not here)."""
    if shutil.which("make") is None:
        pytest.skip("no make on PATH")
    _, c_path, _ = swish
    fw = tmp_path / "fw" / "tools" / "make"
    fw.mkdir(parents=True)
    (fw / "oot.mk").write_text("all:\n\t@test -f src/policy.c && test -f src/policy.h && echo firmware build\n.PHONY: all\n")
    app = tmp_path / "app"
    shutil.copytree(ROOT / "examples" / "crazyflie_app", app, ignore=shutil.ignore_patterns("policy.[ch]", "build"))
    # run as a top-level make (under `make test` MAKELEVEL would make it print "Leaving directory" lines)
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MAKELEVEL", "MFLAGS")}
    done = subprocess.run(["make", "--no-print-directory", f"CRAZYFLIE_BASE={tmp_path / 'fw'}", f"RUN={c_path.parent}"],
                          cwd=app, capture_output=True, text=True, timeout=60, env=dict(env, PWD=str(app)))
    assert done.returncode == 0 and done.stdout.strip().endswith("firmware build"), done.stdout + done.stderr
    assert (app / "src" / "policy.c").read_text() == c_path.read_text()
