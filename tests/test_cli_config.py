"""Config overrides, validation errors and the CLI's exit status on bad input."""
import subprocess
import sys

import pytest

from morpholander_jax.cli import build_parser
from morpholander_jax.config import ConfigError, override, to_json, validate
from morpholander_jax.system import SystemConfig


def test_dotted_override_and_types():
    cfg = override(SystemConfig(), ["levelling.raise_step=5", "n_followers=3", "levelling.raise_band=(4, 12)",
                                    "levelling.enabled=false"])
    assert cfg.levelling.raise_step == 5.0 and cfg.n_followers == 3
    assert cfg.levelling.raise_band == (4.0, 12.0) and cfg.levelling.enabled is False
    assert SystemConfig().levelling.raise_step == 10.0  # the default is untouched
    assert '"raise_step": 5.0' in to_json(cfg)


@pytest.mark.parametrize("item, message", [
    ("levelling.nope=1", "unknown config key 'levelling.nope'"),
    ("n_followers=two", "n_followers: cannot read 'two'"),
    ("levelling=3", "is a section"),
    ("n_followers", "not of the form key=value"),
])
def test_override_errors_name_the_key(item, message):
    with pytest.raises(ConfigError, match=message):
        override(SystemConfig(), [item])


def test_validate_names_nested_key():
    with pytest.raises(ConfigError, match=r"^levelling\.sample_period"):
        validate(override(SystemConfig(), ["levelling.sample_period=0.0511"]))
    with pytest.raises(ConfigError, match=r"^cascade\.att_hz: must divide physics_hz = 600, got 500$"):
        validate(override(SystemConfig(), ["physics_hz=600"]))
    with pytest.raises(ConfigError, match=r"^cascade\.vel_hz: must divide physics_hz = 500, got 300$"):
        validate(override(SystemConfig(), ["cascade.vel_hz=300"]))
    with pytest.raises(ConfigError, match=r"^cascade\.att_hz: must be > 0, got 0$"):
        validate(override(SystemConfig(), ["cascade.att_hz=0"]))
    with pytest.raises(ConfigError, match=r"^n_followers"):
        validate(override(SystemConfig(), ["n_followers=0"]))
    with pytest.raises(ConfigError, match=r"^cone: must be one of \['elliptic', 'pyramidal'\], got 'round'"):
        validate(override(SystemConfig(), ["cone=round"]))


def test_cone_reaches_the_model():
    from morpholander_jax.system import Team
    import mujoco
    assert Team(SystemConfig()).mj_model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert Team(override(SystemConfig(), ["cone=elliptic"])).mj_model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


@pytest.mark.parametrize("args, message", [
    (["bench", "--worlds", "0"], "--worlds needs positive counts"),
    (["demo", "--set", "terrain.difficulty=2"], "terrain.difficulty: must be in [0, 1]"),
    (["demo", "--set", "bogus=1"], "unknown config key 'bogus'"),
    (["demo", "--set", "cascade.att_hz=300"], "cascade.att_hz: must divide physics_hz = 500, got 300"),
    # the physics rate is the system's alone: the cascade has no key of its own for it
    (["demo", "--set", "cascade.physics_hz=1000"], "unknown config key 'cascade.physics_hz'"),
])
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "morpholander_jax", *args, "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if "error" in l]
    assert len(lines) == 1 and message in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("command", [["train"], ["eval", "--policy", "p.npz"], ["sweep", "--config", "s.py"], ["demo"]])
def test_set_takes_several_overrides_per_flag(command):
    args = build_parser().parse_args([*command, "--set", "a=1", "b=2", "--set", "c=3", "--out", "x"])
    assert args.set == ["a=1", "b=2", "c=3"]
    assert build_parser().parse_args(command).set == []
