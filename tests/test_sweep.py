"""Sweeps: specs and their errors, grouping by program structure, a tiny batched sweep
on CPU whose members (differing in PPO numbers, reward weights and the curriculum) train as they
would alone, and resume that skips finished members and only evaluates trained ones."""
import dataclasses
import json
import os
import shutil

import numpy as np
import pytest

from morpholander_jax.cli import main
from morpholander_jax.config import ConfigError, override, validate
from morpholander_jax.evaluate.protocol import Protocol
from morpholander_jax.export.from_run import run_policy
from morpholander_jax.sweep.run import groups, run_sweep
from morpholander_jax.sweep.spec import SweepConfig, members
from morpholander_jax.train.checkpoint import Checkpoints
from morpholander_jax.train.config import TrainConfig

TINY = override(TrainConfig(), [
    "curriculum.hold_fraction=0", "env.task.episode_s=1.0", "ppo.num_timesteps=1600", "ppo.num_evals=3",
    "ppo.num_envs=16", "ppo.batch_size=16", "ppo.num_minibatches=2", "ppo.unroll_length=5",
    "ppo.policy_hidden=(16, 16)", "ppo.value_hidden=(32, 32)",
])
PROTOCOL = dataclasses.replace(Protocol(), experiments=("even",), trials=2, video=False, rest_s=0.2)


def test_grid_random_and_seeds_make_members():
    sweep = SweepConfig(base=TINY, grid=("ppo.learning_rate=1e-4,1e-3", "env.reward.velocity=0.1,0.2,0.3"),
                        random=("ppo.entropy_cost=loguniform(1e-4,1e-2)", "ppo.num_envs=choice(16,32)"),
                        samples=2, seeds=2)
    validate(sweep)
    ms = members(sweep)
    assert len(ms) == 2 * 3 * 2 * 2
    assert [m[0] for m in ms] == [m[0] for m in members(sweep)]  # the same draws every time
    lrs = {c.ppo.learning_rate for _, c in ms}
    ents = {c.ppo.entropy_cost for _, c in ms}
    assert lrs == {1e-4, 1e-3} and len(ents) <= 2 and all(1e-4 <= e <= 1e-2 for e in ents)
    assert {c.seed for _, c in ms} == {0, 1}
    assert ms[0][0] == {"ppo.learning_rate": "0.0001", "env.reward.velocity": "0.1",
                        "ppo.entropy_cost": ms[0][0]["ppo.entropy_cost"], "ppo.num_envs": ms[0][0]["ppo.num_envs"],
                        "seed": "0"}


def test_members_differing_in_batched_keys_share_a_program():
    sweep = SweepConfig(base=TINY, grid=("ppo.learning_rate=1e-4,1e-3", "env.reward.proximity=0.5,1.0",
                                         "curriculum.hold_fraction=0,0.3", "env.task.start_distance=1.0,1.5",
                                         "env.task.hover_height=0.3,0.4"), seeds=2)
    g = groups(sweep)
    assert len(g) == 2 and sorted(map(len, g)) == [32, 32]  # hover_height is structural, the curriculum is not
    ms = members(sweep)
    assert all(len({ms[i][1].env.task.hover_height for i in grp}) == 1 for grp in g)


def test_sweep_help_lists_batched_and_grouping_keys(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    batched, grouping = text.split("Grouping keys:")
    assert all(k in batched for k in ("ppo.learning_rate", "env.reward.velocity", "curriculum.hold_fraction",
                                      "env.task.air_start_fraction", "curriculum.air_start_fraction_change"))
    assert "ppo.num_envs" in grouping and "env.task.scenario" in grouping and "ppo.num_envs" not in batched


@pytest.mark.parametrize("field, value, message", [
    ("grid", ("ppo.lr=1,2",), "unknown config key 'ppo.lr'"),
    ("grid", ("ppo.num_envs=16,1.5",), "ppo.num_envs: cannot read '1.5' as int"),
    ("grid", ("ppo.num_envs=16,24",), "batch_size"),
    ("grid", ("ppo.learning_rate",), "is not of the form key=values"),
    ("grid", ("ppo.learning_rate=1e-4", "ppo.learning_rate=1e-3"), "keys swept twice"),
    ("grid", ("seed=1,2",), "with `seeds`"),
    ("random", ("ppo.learning_rate=normal(0,1)",), "must be uniform(a,b)"),
    ("random", ("ppo.learning_rate=uniform(1,0)",), "two numbers a < b"),
    ("seeds", 0, "seeds: must be >= 1"),
])
def test_bad_sweep_specs_name_the_problem(field, value, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        validate(SweepConfig(base=TINY, **{field: value}))


def test_cli_rejects_a_bad_sweep_before_any_work(tmp_path, capsys):
    cfg = tmp_path / "sweep_bad.py"
    cfg.write_text("from morpholander_jax.sweep.spec import SweepConfig\nSWEEP = SweepConfig(grid=('ppo.lr=1,2',))\n")
    out = tmp_path / "out"
    assert main(["sweep", "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown config key 'ppo.lr'" in err
    assert not out.exists()
    ok = tmp_path / "sweep_ok.py"
    ok.write_text("from morpholander_jax.sweep.spec import SweepConfig\nSWEEP = SweepConfig()\n")
    assert main(["sweep", "--config", str(ok), "--out", str(out), "--set", "seeds=-1"]) == 2
    assert "seeds: must be >= 1" in capsys.readouterr().err and not out.exists()


def _policy_params(directory, first=False):
    """The policy parameters of the latest checkpoint, or with `first` of the first after step 0."""
    ck = Checkpoints(directory)
    try:
        state = ck.restore(min(s for s in ck.steps() if s > 0) if first else ck.latest_step())
    finally:
        ck.close()
    return state["params"]["policy"]["params"]


def _leaves(tree):
    if isinstance(tree, dict):
        return [x for k in sorted(tree) for x in _leaves(tree[k])]
    return [np.asarray(tree)]


def _distance(a, b):
    return float(np.sqrt(sum(np.sum((x - y) ** 2) for x, y in zip(_leaves(a), _leaves(b)))))


# 4 members: hold stage for none or half of the run x 2 draws of learning rate, velocity weight,
# the air starts' change over the land stage and the policy's moving average; every member's start distance shrinks by 0.3 m
SWEPT = SweepConfig(base=override(TINY, ["curriculum.start_distance_change=-0.3", "env.task.hold_radius=0.2"]),
                    grid=("curriculum.hold_fraction=0,0.5",),
                    random=("ppo.learning_rate=loguniform(3e-4,1e-3)", "env.reward.velocity=uniform(0.2,0.5)",
                            "curriculum.air_start_fraction_change=uniform(-0.3,0.3)", "ppo.policy_ema=uniform(0.5,0.9)"),
                    samples=2, seeds=1, protocol=PROTOCOL, compare_sequential=True)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    sweep = SWEPT
    out = tmp_path_factory.mktemp("sweep")
    rows = run_sweep(sweep, out, show_progress=False)
    return sweep, out, rows


@pytest.mark.timeout(2700)
def test_sweep_trains_all_members_in_one_group_and_writes_the_tables(swept):
    sweep, out, rows = swept
    assert [r["member"] for r in rows] == ["m000", "m001", "m002", "m003"]
    assert all(r["group_size"] == 4 and r["env_steps"] == 1600 for r in rows)
    assert all(r["even_success"] is not None and r["train_error_cm"] > 0 for r in rows)
    log = json.loads((out / "groups.json").read_text())
    assert len(log) == 1 and log[0]["members"] == ["m000", "m001", "m002", "m003"] and log[0]["speedup"] > 0
    text = (out / "sweep.csv").read_text().splitlines()
    assert text[0].startswith("member,curriculum.hold_fraction,ppo.learning_rate,env.reward.velocity,"
                              "curriculum.air_start_fraction_change,ppo.policy_ema,seed,even_shift_cm,even_success,even_crashes,"
                              "even_crash_rate") and len(text) == 5
    values = [v for v, _ in members(sweep)]
    assert values[3]["curriculum.hold_fraction"] == "0.5" and values[0]["ppo.learning_rate"] != values[1]["ppo.learning_rate"]
    assert f"| m003 | 0.5 | {values[3]['ppo.learning_rate']} |" in (out / "sweep.md").read_text()
    assert (out / "sweep.png").stat().st_size > 0 and (out / "curves.png").stat().st_size > 0
    for m, v in (("m000", values[0]), ("m003", values[3])):
        assert (out / "members" / m / "eval" / "results.json").is_file()
        policy = run_policy(out / "members" / m)
        assert policy.header["env_config"]["reward"]["velocity"] == float(v["env.reward.velocity"])
        # the exported policy is the member's moving average, not its last trained weights
        ck = Checkpoints(out / "members" / m / "checkpoints", read_only=True)
        state = ck.restore(policy.header["source"]["checkpoint"])
        ck.close()
        kernel = policy.layers[1][0]
        assert np.array_equal(kernel, np.asarray(state["policy_average"]["params"]["hidden_1"]["kernel"], np.float64))
        assert not np.allclose(kernel, state["params"]["policy"]["params"]["hidden_1"]["kernel"])
    # the hold stage is each member's own: half the run for m002 and m003, none for m000 and m001
    stages = {m: [json.loads(t)["stage"] for t in (out / "members" / m / "metrics.jsonl").read_text().splitlines()]
              for m in ("m000", "m002")}
    assert stages == {"m000": ["land", "land"], "m002": ["hold", "land"]}


def _first_epoch(directory):
    row = json.loads((directory / "metrics.jsonl").read_text().splitlines()[0])
    # not training/kl_mean: the KL of each update (about 150 in this tiny config) amplifies the
    # float reassociation of batching well past 1e-3
    return np.array([row[k] for k in sorted(row) if k.startswith(("episode/", "training/")) and k != "training/kl_mean"])


@pytest.mark.timeout(1500)
def test_batched_member_trains_as_it_would_alone(swept):
    """Each member trained batched matches the same member trained alone (K=1), its curriculum
    included (hold stage, air starts and start distance traced per member): the first
    interval's episode returns, landing errors and losses agree to 1e-3 while the members differ
    from one another by far more; after that interval and after training, each member's policy is
    nearer its lone twin than any other member's. Exact equality is not expected: batching
    reassociates float sums in MJX's solver and the matmuls, and training amplifies that: after
    the first interval one member's twin was 0.53 of the distance to its nearest other member
    away (2 CPU cores)."""
    _, out, _ = swept
    ids = ("m000", "m001", "m002", "m003")
    first = {m: _first_epoch(out / "members" / m) for m in ids}
    first_alone = {m: _first_epoch(out / "members" / m / "alone") for m in ids}
    for m in ids:
        np.testing.assert_allclose(first[m], first_alone[m], rtol=1e-3, atol=1e-4)
        assert min(np.max(np.abs(first[m] - first[o]) / (np.abs(first[o]) + 1e-3)) for o in ids if o != m) > 1e-2
    for first_ck in (True, False):
        params = {m: _policy_params(out / "members" / m / "checkpoints", first_ck) for m in ids}
        alone = {m: _policy_params(out / "members" / m / "alone" / "checkpoints", first_ck) for m in ids}
        for m in ids:
            gap = _distance(params[m], alone[m])
            others = min(_distance(params[m], alone[o]) for o in ids if o != m)
            assert gap < others, (m, first_ck, gap, others)


@pytest.mark.timeout(1500)
def test_resume_skips_finished_members(swept):
    """Killed after m002 trained but before its evaluation: m002 is only evaluated. Killed
    before m003's group was logged: m003 trains again. m000 and m001 are left alone."""
    sweep, out, rows = swept
    members_dir = out / "members"
    keep = members_dir / "m000" / "row.json"
    stamp = keep.stat().st_mtime_ns
    m002 = _policy_params(members_dir / "m002" / "checkpoints")
    m003 = _policy_params(members_dir / "m003" / "checkpoints")
    logged = {m: (members_dir / m / "metrics.jsonl").stat().st_mtime_ns for m in ("m002", "m003")}
    for m in ("m002", "m003"):
        os.remove(members_dir / m / "row.json")
        shutil.rmtree(members_dir / m / "eval")
    log_path = out / "groups.json"
    log = json.loads(log_path.read_text())
    log[0]["members"].remove("m003")
    log_path.write_text(json.dumps(log))
    again = run_sweep(sweep, out, show_progress=False)
    assert keep.stat().st_mtime_ns == stamp
    log = json.loads(log_path.read_text())
    assert [e["members"] for e in log] == [["m000", "m001", "m002"], ["m003"]]
    assert [r["member"] for r in again] == ["m000", "m001", "m002", "m003"]
    assert (members_dir / "m002" / "eval" / "results.json").is_file()
    assert _distance(m002, _policy_params(members_dir / "m002" / "checkpoints")) == 0.0
    assert (members_dir / "m002" / "metrics.jsonl").stat().st_mtime_ns == logged["m002"]
    assert (members_dir / "m003" / "metrics.jsonl").stat().st_mtime_ns != logged["m003"]
    retrained = _policy_params(members_dir / "m003" / "checkpoints")
    assert _distance(m003, retrained) < 0.5 * _distance(m003, m002)
    with pytest.raises(ConfigError, match="holds a different sweep"):
        run_sweep(dataclasses.replace(sweep, seeds=2), out, show_progress=False)
