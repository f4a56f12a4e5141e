"""Evaluation: metrics on hand-made trajectories, held-out terrains, the eval command end to end."""
import json

import jax
import mujoco
import numpy as np
import pytest

from morpholander_jax.cli import main
from morpholander_jax.envs import LandingEnv
from morpholander_jax.envs.config import EnvConfig, TaskConfig
from morpholander_jax.envs.randomization import heldout_terrain_ids, randomization_fn, training_terrain_id
from morpholander_jax.evaluate import video
from morpholander_jax.evaluate.metrics import experiment_metrics, touchdowns
from morpholander_jax.evaluate.plots import axis_limit, levelling_trial
from morpholander_jax.evaluate.trajectories import Trajectories
from morpholander_jax.system import Team
from policy_fixtures import linear_policy

DT = 0.02
REST_Z = 0.015


def _synthetic(W=2, T=120, F=2) -> Trajectories:
    """Pads fixed at (0, +-0.1, 0.2); every follower hovers 0.5 m above its pad until it lands."""
    pad = np.zeros((W, T, F, 3))
    pad[..., 1] = np.where(np.arange(F) % 2 == 0, 0.1, -0.1)
    pad[..., 2] = 0.2
    pos = pad + np.array([0.0, 0.0, 0.5])
    z = lambda w, f, t0, dx, dy: (pos.__setitem__((w, slice(t0, None), f), pad[w, t0:, f] + [dx, dy, REST_Z]))  # noqa: E731
    z(0, 0, 40, 0.01, 0.0)  # trial 0: follower 0 rests 1 cm off from step 40 on
    z(0, 1, 30, 0.0, -0.02)  # follower 1 rests 2 cm off from step 30
    pos[0, 60:62, 1, 2] += 0.05  # ... hops at 60-61, so its touchdown is the second rest, from 62
    z(1, 0, 10, 0.03, 0.04)  # trial 1: follower 0 rests 5 cm off from 10
    # trial 1, follower 1 never lands; the trial crashes at step 100
    crash = np.zeros((W, T), bool)
    crash[1, 100:] = True
    vel = np.zeros_like(pos)
    return Trajectories(pos=pos, vel=vel, pad=pad, target=pad, hover=np.zeros((W, T)), crash=crash,
                        blowup=np.zeros((W, T), bool), leader_quat=np.tile([1.0, 0, 0, 0], (W, T, 1)),
                        leader_tilt=np.zeros((W, T)), leg_x=np.zeros((W, T, 4)), qpos=np.zeros((W, T, 1)),
                        terrain_ids=np.array([1, 3]), dt=DT, rest_z=REST_Z, pad_half=0.1, land_height=0.01,
                        land_speed=0.05)


def test_touchdowns_and_metrics_by_hand():
    tr = _synthetic()
    assert touchdowns(tr, rest_s=1.0).tolist() == [[40, 62], [10, -1]]
    m = experiment_metrics(tr, rest_s=1.0)
    o = m["overall"]
    assert o["landing_shift_cm"]["n"] == 3
    assert o["landing_shift_cm"]["mean"] == pytest.approx((1 + 2 + 5) / 3)
    assert o["landing_shift_cm"]["max"] == pytest.approx(5.0)
    assert o["success_rate"] == pytest.approx(0.75) and o["trial_success_rate"] == pytest.approx(0.5)
    assert o["time_to_land_s"]["mean"] == pytest.approx((40 + 62 + 10) * DT / 3)
    assert o["crashes"] == 1  # trial 1 crashed before its second follower landed
    assert m["per_follower"][1]["success_rate"] == pytest.approx(0.5)
    assert m["per_trial"]["landing_shift_cm"][1][1] is None
    # trial 0: both hover 0.2 m apart horizontally at first; the minimum is after both are down
    down = np.linalg.norm([0.01 - 0.0, 0.1 - (-0.1 - 0.02)])
    assert m["per_trial"]["inter_drone_min_cm"][0] == pytest.approx(100 * min(0.2, down))
    per_trial = m["per_trial"]["inter_drone_min_cm"]
    assert o["inter_drone_min_cm"] == pytest.approx(min(per_trial))
    assert o["inter_drone_trial_min_mean_cm"] == pytest.approx(np.mean(per_trial))


def test_hover_and_short_rests_do_not_count():
    tr = _synthetic()
    hover = np.ones_like(tr.hover)
    assert (touchdowns(Trajectories(**{**tr.__dict__, "hover": hover}), 1.0) == -1).all()
    assert touchdowns(tr, rest_s=2.0)[0].tolist() == [-1, -1]  # 80 steps at rest < 100 needed
    fast = Trajectories(**{**tr.__dict__, "vel": np.full_like(tr.vel, 0.1)})
    assert (touchdowns(fast, 1.0) == -1).all()


def test_landing_plot_shows_every_landing():
    """The landing-position panel's square view covers the farthest landing (a 6.4 cm shift was
    clipped by the old fixed view, half the pad half width: 4.4 cm) and keeps a 3 cm minimum."""
    pts = [np.array([[1.0, -0.5]]), np.array([[-6.4, 2.0], [0.2, 0.1]])]
    assert axis_limit(pts) == pytest.approx(1.15 * 6.4)
    assert axis_limit([np.array([[0.4, 0.3]])]) == 3.0
    assert axis_limit([]) == 3.0


def test_levelling_plot_shows_the_most_tilted_trial():
    """The figure is of the trial with the largest peak tilt, not trial 0 (whose leader may never
    tilt while another's goes to 11.8 deg)."""
    tilt = np.zeros((4, 50))
    tilt[0, 10] = 0.0005
    tilt[2, 20:30] = np.linspace(0.2, 0.0, 10)
    tilt[3, 5] = 0.1
    assert levelling_trial(tilt) == 2


def test_trajectories_round_trip(tmp_path):
    tr = _synthetic()
    tr.save(tmp_path / "t.npz")
    back = Trajectories.load(tmp_path / "t.npz")
    assert experiment_metrics(back) == experiment_metrics(tr)


def test_heldout_terrains_never_trained_on():
    ids = heldout_terrain_ids(seed=0, n=64)
    assert np.all(ids % 2 == 1) and len(set(ids.tolist())) == 64
    assert not set(heldout_terrain_ids(1, 64).tolist()) & set(ids.tolist())
    train_ids = jax.vmap(training_terrain_id)(jax.random.split(jax.random.PRNGKey(0), 4096))
    assert np.all(np.asarray(train_ids) % 2 == 0)
    # the real training randomization draws terrains none of which is a held-out one
    env = LandingEnv(EnvConfig(task=TaskConfig(scenario="uneven")))
    team = env.team
    trained, axes = randomization_fn(env)(env.sys, jax.random.split(jax.random.PRNGKey(0), 16))
    heldout, _ = randomization_fn(env, terrain_ids=ids[:16])(env.sys, jax.random.split(jax.random.PRNGKey(1), 16))
    a = np.asarray(jax.vmap(team.heights_of, in_axes=(axes,))(trained))
    b = np.asarray(jax.vmap(team.heights_of, in_axes=(axes,))(heldout))
    assert np.ptp(a) > 0.01 and np.ptp(b) > 0.01
    assert min(np.abs(x - y).max() for x in a for y in b) > 1e-4
    assert np.allclose(b[3], team.terrain_heights(jax.random.PRNGKey(int(ids[3]))), atol=1e-6)


@pytest.fixture(scope="module")
def relocated_eval(tmp_path_factory):
    """`eval` of a proportional guidance law on the relocated experiment (2 trials, no video)."""
    tmp = tmp_path_factory.mktemp("eval")
    linear_policy(tmp / "guide.npz", gain=3.0)
    out = tmp / "out"
    rc = main(["eval", "--policy", str(tmp / "guide.npz"), "--experiment", "relocated", "--trials", "2",
               "--seed", "3", "--out", str(out), "--no-video", "--no-progress"])
    return rc, out


@pytest.mark.timeout(900)
def test_eval_lands_and_writes_everything(relocated_eval):
    rc, out = relocated_eval
    assert rc == 0
    results = json.loads((out / "results.json").read_text())
    m = results["experiments"]["relocated"]
    assert m["overall"]["success_rate"] == 1.0 and m["overall"]["crashes"] == 0
    assert m["overall"]["landing_shift_cm"]["max"] < 2.0
    assert 4.0 < m["overall"]["time_to_land_s"]["mean"] < 8.0  # after the leader halts at 3.5 s
    assert m["paper_shift_cm"] == 3.5 and "| relocated | 3.50 |" in (out / "results.md").read_text()
    tr = Trajectories.load(out / "trajectories_relocated.npz")
    assert tr.shape == (2, 451, 2)
    assert json.loads(json.dumps(experiment_metrics(tr))) == {k: v for k, v in m.items() if k != "paper_shift_cm"}
    assert set(tr.terrain_ids.tolist()) == set(heldout_terrain_ids(3, 2).tolist())
    lead = np.linalg.norm(tr.pad[:, -1, 0, :2] - tr.pad[:, 0, 0, :2], axis=-1)
    assert np.all(np.abs(lead - 0.5) < 0.05)  # the leader really relocated by relocate_distance
    # the leader stays level on its pads' terrain, so the tilt gate keeps every foot down (without
    # it, a level leader raised all four feet to the limit in 12 of 16 trials)
    assert np.all(tr.leg_x == 0.0)
    for f in ("landing_positions.png", "trajectories_3d.png", "levelling_relocated.png"):
        assert (out / f).stat().st_size > 10_000


def test_eval_bad_input_exit_2_and_writes_nothing(tmp_path, capsys):
    linear_policy(tmp_path / "guide.npz")
    out = tmp_path / "out"
    assert main(["eval", "--policy", str(tmp_path / "guide.npz"), "--set", "task.nope=1", "--out", str(out)]) == 2
    assert "nope" in capsys.readouterr().err
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    assert main(["eval", "--policy", str(tmp_path / "bad.npz"), "--out", str(out)]) == 2
    assert "truncated or corrupt" in capsys.readouterr().err
    assert main(["eval", "--policy", str(tmp_path / "guide.npz"), "--seed", "-1", "--out", str(out)]) == 2
    assert not out.exists()


def test_video_renders_or_says_why(tmp_path, monkeypatch):
    team = Team()
    qpos = np.tile(team.mj_model.qpos0, (3, 1))
    qpos[:, team.index.leader_qpos + 2] += [0.2, 0.4, 0.6]  # a moving leader: distinct frames
    points = np.zeros((2, 3))
    why = video.render_gif(team.mj_model, team.index.hfield, None, qpos, DT, tmp_path / "a.gif", points, size=(64, 48))
    if why is None:
        from PIL import Image
        gif = Image.open(tmp_path / "a.gif")
        assert gif.n_frames == 2 and gif.size == (64, 48)  # 3 poses at 50 Hz, every 2nd at 25 fps
    else:
        assert "OpenGL" in why and not (tmp_path / "a.gif").exists()

    def no_gl(*a, **k):
        raise RuntimeError("no display")

    monkeypatch.setattr(mujoco, "GLContext", no_gl)
    why = video.render_gif(team.mj_model, team.index.hfield, None, qpos, DT, tmp_path / "b.gif", points)
    assert why is not None and "no display" in why and not (tmp_path / "b.gif").exists()
