"""A run folder's files under faults, without training: checkpoints cut, missing files or of
another layout are skipped and kept, a write left unfinished is neither listed nor in the way,
pruning keeps a checkpoint that restores, a cut last metrics row is dropped, and a stop request
is a flag. The trainer's own faults (kills, signals, a full disk) are in test_train_run.py."""
import json
import os
import shutil
import signal

import numpy as np
import pytest

from morpholander_jax.files import remove_leftovers
from morpholander_jax.train.checkpoint import Checkpoints, Unreadable, conform
from morpholander_jax.train.logger import RunLogger, keep_rows_until, read_metrics
from morpholander_jax.train.orbax_reports import one_line, write_error
from morpholander_jax.train.stop import StopRequests, Stopped

TEMPLATE = {"params": {"w": np.zeros((4, 3), np.float32), "b": np.zeros(3, np.float32)}, "count": np.int32(0)}


def _state(step):
    return {"params": {"w": np.full((4, 3), step, np.float32), "b": np.arange(3, dtype=np.float32)},
            "count": np.int32(step)}


def _save(ck, step, landed=0.0, score=50.0, state=None):
    ck.save(step, _state(step) if state is None else state,
            {"stage": 0, "evals_done": 0, "eval": {"landed_fraction": landed, "landing_score_cm": score}})


def _cut(folder):
    """Every file of a checkpoint cut to half its length, as a copy that ran out of space does."""
    for p in folder.rglob("*"):
        if p.is_file():
            os.truncate(p, p.stat().st_size // 2)


def _load(ck):
    return lambda step: ck.restore(step, TEMPLATE)


def test_latest_and_best_skip_what_does_not_restore_and_keep_it(tmp_path):
    ck = Checkpoints(tmp_path / "c", keep=10)
    for s in (10, 20, 30, 40):
        _save(ck, s, score=100.0 - s)  # later is better
    _save(ck, 50, state={"params": {"w": np.zeros((5, 3), np.float32), "b": np.zeros(3, np.float32)},
                         "count": np.int32(50)})  # another config's layout
    ck.close()
    _cut(tmp_path / "c" / "40")
    shutil.rmtree(tmp_path / "c" / "30" / "state" / "d")  # missing files
    said = []
    ck = Checkpoints(tmp_path / "c", read_only=True, warn=said.append)
    step, how, state = ck.pick("latest", _load(ck))
    assert (step, how) == (20, "latest") and state["params"]["w"][0, 0] == 20
    assert [m.split()[1].rsplit("/", 1)[1] for m in said] == ["50", "40", "30"]
    assert all("\n" not in m and m.endswith("skipped (left as it is)") for m in said)
    assert "state/params/w is float32[5, 3], this run's is float32[4, 3]" in said[0]
    assert "40 does not restore: state: JSONDecodeError" in said[1] and "30 does not restore: state" in said[2], said
    said.clear()
    ck2 = Checkpoints(tmp_path / "c", read_only=True, warn=said.append)
    step, how, _ = ck2.pick("best", _load(ck2))
    assert step == 20 and how.startswith("best of 5 by evaluation") and len(said) == 3
    with pytest.raises(Unreadable, match="40 does not restore"):
        ck2.pick(40, _load(ck2))
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["10", "20", "30", "40", "50"]  # all kept
    ck.close()
    ck2.close()


def test_none_restores_is_one_line(tmp_path):
    ck = Checkpoints(tmp_path / "c")
    _save(ck, 10)
    _save(ck, 20)
    ck.close()
    for s in ("10", "20"):
        _cut(tmp_path / "c" / s)
    said = []
    ck = Checkpoints(tmp_path / "c", read_only=True, warn=said.append)
    with pytest.raises(ValueError, match="none of its 2 checkpoints restores") as e:
        ck.pick("latest", _load(ck))
    assert "\n" not in str(e.value) and "20 does not restore" in str(e.value) and not said
    ck.close()


def test_pruning_keeps_the_good_checkpoint_and_the_skipped_ones(tmp_path):
    """keep=1 with the two newest unreadable: the one that restores is not pruned in their
    favour, nor are they; a new checkpoint at a skipped one's step moves that one aside."""
    ck = Checkpoints(tmp_path / "c", keep=3)
    for s, score in ((10, 50.0), (20, 40.0), (30, 30.0)):
        _save(ck, s, score=score)
    ck.close()
    _cut(tmp_path / "c" / "20")
    _cut(tmp_path / "c" / "30")
    said = []
    look = Checkpoints(tmp_path / "c", read_only=True, warn=said.append)
    step, _, _ = look.pick("latest", _load(look))
    assert step == 10 and set(look.unreadable) == {20, 30}
    look.close()
    ck = Checkpoints(tmp_path / "c", keep=1, clean=True, warn=said.append)
    ck.unreadable.update(look.unreadable)
    ck.prune()
    assert ck.steps() == [10, 20, 30]
    _save(ck, 20, score=45.0)  # the resumed run writes step 20 again
    assert ck.steps() == [20, 30] and (tmp_path / "c" / "20.unreadable").is_dir()
    assert "moved to" in said[-1] and "20.unreadable" in said[-1]
    assert ck.restore(20, TEMPLATE)["params"]["w"][0, 0] == 20
    ck.close()


def test_an_unfinished_write_is_not_listed_and_not_in_the_way(tmp_path):
    ck = Checkpoints(tmp_path / "c")
    _save(ck, 10)
    ck.close()
    for name in ("20.orbax-checkpoint-tmp", "30.orbax-checkpoint-tmp"):  # as a kill mid-write leaves them
        shutil.copytree(tmp_path / "c" / "10", tmp_path / "c" / name)
    _cut(tmp_path / "c" / "20.orbax-checkpoint-tmp")
    look = Checkpoints(tmp_path / "c", read_only=True)
    assert look.steps() == [10]
    look.close()
    assert (tmp_path / "c" / "30.orbax-checkpoint-tmp").is_dir()  # a reader leaves them
    ck = Checkpoints(tmp_path / "c", clean=True)
    _save(ck, 20)
    assert ck.steps() == [10, 20] and ck.restore(20, TEMPLATE)["count"] == 20
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["10", "20"]
    ck.close()


def test_conform_names_the_leaf_that_differs():
    saved = {"params": {"w": np.zeros((4, 3), np.float32), "b": np.zeros(3, np.float32)}, "count": np.int32(1)}
    assert conform(saved, TEMPLATE)["count"] == 1
    with pytest.raises(ValueError, match="params/b is missing"):
        conform({"params": {"w": saved["params"]["w"]}, "count": np.int32(1)}, TEMPLATE)
    with pytest.raises(ValueError, match="extra is not in this run's layout"):
        conform({**saved, "extra": np.ones(2)}, TEMPLATE)
    with pytest.raises(ValueError, match="count is int64"):
        conform({**saved, "count": np.int64(1)}, TEMPLATE)


def test_a_cut_last_metrics_row_is_dropped(tmp_path):
    log = RunLogger(tmp_path, tensorboard=False)
    for step in (0, 10, 20):
        log.log(step, 1.0, {"eval/x": float(step)})
    log.close()
    path = tmp_path / "metrics.jsonl"
    whole = path.read_bytes()
    path.write_bytes(whole + json.dumps({"step": 30, "eval/x": 3.0}).encode()[:17])  # a write cut short
    assert [r["step"] for r in read_metrics(path)] == [0, 10, 20]
    assert [r["step"] for r in keep_rows_until(path, 10)] == [0, 10]
    assert path.read_bytes() == b"".join(whole.splitlines(keepends=True)[:2])
    path.write_bytes(b'{"step": 0}\n{"st\n{"step": 2}\n')
    with pytest.raises(ValueError, match="line 2 is not JSON"):
        read_metrics(path)


def test_a_stop_request_is_a_flag_and_a_second_signal_acts_as_before():
    got = []
    previous = signal.signal(signal.SIGTERM, lambda s, f: got.append(s))
    try:
        with StopRequests() as stop:
            assert not stop()
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop() and stop.signum == signal.SIGTERM and not got
            os.kill(os.getpid(), signal.SIGTERM)  # the second: the handler there was before
            assert got == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGTERM) is not stop._request
    finally:
        signal.signal(signal.SIGTERM, previous)
    e = Stopped(signal.SIGINT, 640, "run/checkpoints/640", "run")
    assert e.exit_status == 130 and "stopped by SIGINT at 640 env steps" in str(e)
    assert Stopped(signal.SIGTERM, 0, None, "run").exit_status == 143


def test_leftovers_of_atomic_writes_are_removed(tmp_path):
    for name in (".final.json.0a1b2c3d4e5f.tmp", ".config.json.ffffffffffff.tmp", "final.json", ".other.tmp"):
        (tmp_path / name).write_text("{")
    remove_leftovers(tmp_path / "final.json")
    remove_leftovers(tmp_path / "config.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.tmp", "final.json"]


def test_a_failed_write_is_an_os_error_naming_the_checkpoint(tmp_path):
    """tensorstore reports a full disk as a ValueError ending in its errno."""
    got = write_error(ValueError('RESOURCE_EXHAUSTED: Error writing "w/0.0" ... No space left on device '
                                 "[os_error_code='28']"), tmp_path / "640")
    assert isinstance(got, OSError) and got.errno == 28 and got.filename == str(tmp_path / "640")
    assert got.strerror == os.strerror(28)
    other = TypeError("not a write")
    assert write_error(other, tmp_path) is other
    assert one_line(ValueError("first\nsecond")) == "ValueError: first"
