"""``curiosa bench loop`` on a small COIL-like folder (not a timed test)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from curiosa.bench.loop import run_loop_bench
from curiosa.errors import DatasetError, ParameterError

FIXTURES = Path(__file__).parent / "fixtures"


def _coil(root: Path) -> Path:
    """A COIL-100 folder of 100 objects x 36 views, every one a real view of the
    fixtures (as tests/test_robot.py builds it)."""
    src = sorted((FIXTURES / "coil").glob("obj*__0.png"))
    root.mkdir()
    for o in range(1, 101):
        for a in range(0, 360, 10):
            (root / f"obj{o}__{a}.png").symlink_to(src[(o + a // 10) % len(src)])
    return root


@pytest.mark.timeout(600)
def test_bench_loop_runs_the_learning_loop_and_reports(tmp_path):
    coil = _coil(tmp_path / "coil")
    bgs = [FIXTURES / "saliency_mini"]
    res = run_loop_bench(coil, bgs, frames=20, methods=("lite",), sample=8, out=tmp_path,
                         progress=False, n_objects=2, learn_views=27, cascade=True,
                         cascade_seconds=2.0)
    for f in ("loop.md", "loop.json", "loop.png"):
        assert (tmp_path / f).stat().st_size > 0
    saved = json.loads((tmp_path / "loop.json").read_text())
    (run,) = saved["runs"]
    assert run["frames"] == 20 and saved["protocol"]["frames"] == 20
    assert [s["frames"] for s in run["samples"]] == [8, 16, 20]
    assert run["groups"] >= 1 and run["fragments"] >= run["groups"]
    assert all(run["ms_per_frame"][s] > 0 for s in ("detect", "extract", "learn"))
    assert run["cpu_ms_per_frame"] > 0 and run["memory_file_mb"] > 0
    # with cascades the learner holds the frames for their negatives, all 20 here
    assert run["samples"][-1]["frames_held"] == 20
    assert run["cascade_params"]["max_training_time"] == 2.0
    # trained off the loop, on one worker: not waited for at the end
    assert run["cascade_workers"] == 1 and saved["protocol"]["cascade_workers"] == 1
    assert all(k in s for s in run["samples"] for k in ("cascades_training", "cascades_queued"))
    assert "trained off the loop on 1 worker" in (tmp_path / "loop.md").read_text()
    lag = run["cascade_lag_frames"]  # None when no cascade was stored within the run
    assert lag is None or 0 <= lag["median"] <= lag["max"] < 20
    assert "lite" in res["summary"] and "--cascade --cascade-seconds 2" in saved["rerun"]
    md = (tmp_path / "loop.md").read_text()
    assert "| memory file (MB) |" in md and "loop.png" in md
    # (the run's memory is reopened in the run: it checks that nothing was lost)


def test_bench_loop_errors_name_the_problem(tmp_path):
    bgs = [FIXTURES / "saliency_mini"]
    with pytest.raises(ParameterError, match="methods"):
        run_loop_bench(tmp_path, bgs, methods=("surf",), out=tmp_path)
    with pytest.raises(ParameterError, match="frames"):
        run_loop_bench(tmp_path, bgs, frames=0, out=tmp_path)
    with pytest.raises(ParameterError, match="cascade_seconds"):
        run_loop_bench(tmp_path, bgs, cascade=True, cascade_seconds=0, out=tmp_path)
    with pytest.raises(DatasetError, match="COIL-100"):
        run_loop_bench(tmp_path / "no coil", bgs, out=tmp_path, n_objects=2, learn_views=27)
    with pytest.raises(ParameterError, match="learn_views"):
        run_loop_bench(tmp_path, bgs, out=tmp_path, learn_views=30)
    assert not (tmp_path / "loop.md").exists()


def test_cascade_lags_count_frames_from_queueing_to_storing():
    from types import SimpleNamespace

    from curiosa.bench.loop import _cascade_lags

    a, ab = frozenset({1}), frozenset({1, 2})
    learner = SimpleNamespace(cascades={}, cascades_waiting_=[a], cascades_training_=[])
    queued, lags = {}, []
    _cascade_lags(learner, 0, {}, queued, lags)  # {1} queued at frame 0
    learner.cascades_waiting_, learner.cascades_training_ = [], [ab]  # it grew into {1, 2}
    _cascade_lags(learner, 2, {}, queued, lags)
    assert lags == [] and queued == {a: 0, ab: 2}
    learner.cascades_training_ = []
    learner.cascades = {1: object()}  # stored at frame 5: 5 frames after the first queueing
    _cascade_lags(learner, 5, {}, queued, lags)
    assert lags == [5] and queued == {}
    before = {g: id(c) for g, c in learner.cascades.items()}
    _cascade_lags(learner, 6, before, queued, lags)  # nothing new
    learner.cascades = {**learner.cascades, 7: object()}  # trained inside its frame
    _cascade_lags(learner, 9, before, queued, lags)
    assert lags == [5, 0]
