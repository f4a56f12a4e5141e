"""`demo`: the default terrain makes Algorithm 1 act, and the set-points it records level the leader."""
import jax.numpy as jnp
import numpy as np

from morpholander_jax.demo import run_demo
from morpholander_jax.sim import terrain
from morpholander_jax.system import SystemConfig, Team


def test_default_demo_levels_the_leader(tmp_path):
    cfg = SystemConfig()
    lev = cfg.levelling
    summary = run_demo(tmp_path, seconds=3.1, cfg=cfg)  # 1550 ticks: three 500-tick scans and part of a fourth
    rec = np.load(tmp_path / "trajectory.npz")
    assert (tmp_path / "demo.png").stat().st_size > 0
    x, tilt_deg = rec["leg_setpoint"], np.degrees(rec["leader_tilt"])
    assert x.shape == (1550, 4) and np.any(x > 0)

    # The set-points that level the base: each foot lifted by its ground's height above the lowest
    # foot's, in whole raise steps (raise_step 10 of x_max 100 = 1 cm of max_lift 10 cm).
    team = Team(cfg)
    sx, sy, _, _ = team.hfield_size
    ground = np.asarray(terrain.height_at(jnp.asarray(rec["heights"]), team.foot_xy(jnp.zeros(2), jnp.zeros(())), sx, sy))
    step_m = lev.raise_step / lev.x_max * lev.max_lift
    level_x = lev.raise_step * np.round((ground - ground.min()) / step_m)
    np.testing.assert_array_equal(level_x, [0, 0, 0, 20])  # leg 3's foot 2.2 cm above the lowest
    np.testing.assert_array_equal(x[-1], level_x)
    assert summary["final_leg_setpoints"] == level_x.tolist()

    t = rec["t"]
    before = tilt_deg[(t > 0.5) & (t < lev.start_time)]  # standing, before the first decision
    assert before.min() > 4 * lev.tilt_gate  # tilted well above the gate, so Algorithm 1 runs
    assert tilt_deg[-1] < lev.tilt_gate and summary["final_tilt_deg"] < lev.tilt_gate
