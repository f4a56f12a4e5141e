"""The throughput benchmark's configurations are valid PPO setups at every world count."""
import pytest

from morpholander_jax.config import validate
from morpholander_jax.bench.throughput import format_perf, train_config
from morpholander_jax.train.config import TrainConfig
from morpholander_jax.train.plan import plan


@pytest.mark.parametrize("worlds", [8, 32, 1024, 4096, 16384])
def test_train_bench_config_is_valid(worlds):
    cfg = train_config(worlds, 5, TrainConfig())
    validate(cfg)
    stages = plan(cfg)
    assert [s.name for s in stages] == ["train"] and stages[0].evals == 2 and stages[0].steps_per_eval == 5
    assert cfg.ppo.batch_size * cfg.ppo.num_minibatches == 4 * worlds or worlds < 8


def test_format_perf_tables():
    report = {"env": [{"worlds": 64, "compile_s": 3.0, "env_steps_per_s": 1.5e4, "physics_steps_per_s": 1.5e5,
                       "peak_memory_gib": None}],
              "train": [{"worlds": 64, "compile_s": 40.0, "train_sps": 2e5, "epoch_s": 1.25, "peak_memory_gib": 2.5}]}
    text = format_perf(report)
    assert "| 64 | 3.0 | 1.5e+04 | 1.5e+05 | - |" in text and "| 64 | 40.0 | 2e+05 | 1.25 | 2.5 |" in text


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_profile_variants_change_what_they_name():
    from morpholander_jax.bench.profile import format_profile, profile
    from morpholander_jax.system import SystemConfig, Team

    rows = profile(Team(SystemConfig()), worlds=2, steps=3, repeats=1)
    by = {r.name: r for r in rows}
    assert list(by) == ["team", "mjx.step", "no contacts", "no constraints", "solver 1/1"]
    assert by["team"].ncon == by["mjx.step"].ncon == by["solver 1/1"].ncon == 72  # 12 hfield pairs x 4 + 24 x 1
    assert by["no contacts"].ncon == 0 and by["no constraints"].nefc == 0
    assert by["team"].nefc == by["mjx.step"].nefc > by["no contacts"].nefc
    assert all(r.steps_per_s > 0 and r.worlds == 2 for r in rows)
    assert "| 2 | no contacts | 0 |" in format_profile(rows)
