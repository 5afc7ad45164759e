"""The evaluation runner: methods, parallel run on dask, report files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from curiosa.errors import ParameterError
from curiosa.evaluation import (
    available_methods,
    evaluate,
    evaluate_batch,
    learned_available,
    resolve_methods,
)
from curiosa.parallel import local_cluster

MINI = Path(__file__).parent / "fixtures" / "saliency_mini"
PEER_ROWS = {r for r in available_methods()[0] if "+" in r}
needs_peers = pytest.mark.skipif(not PEER_ROWS, reason="curiosa.peers not available")


def _in_unit(x: float) -> bool:
    return 0.0 <= x <= 1.0 + 1e-9


def _check_summary(s: dict, rows: list[str], n: int) -> None:
    assert s["n_images"] == n
    assert s["rows"] == rows
    for r in rows:
        m = s["methods"][r]
        assert m["n"] == n, r
        for v in (*m["thesis"].values(), m["fbeta_binary"], m["empty_fraction"]):
            assert _in_unit(v), (r, v)
        for k in ("fbeta_adaptive", "fbeta_max", "mae", "s_measure", "e_adaptive", "e_mean"):
            assert _in_unit(m["map"][k]), (r, k)
        assert m["ms_per_image"] > 0
    for im in s["images"]:
        assert set(im["scores"]) == set(rows)


def test_resolve_methods():
    rows, notes = resolve_methods(None)
    assert rows[0] == "curiosa" and "curiosa-thesis" in rows
    assert resolve_methods("curiosa-thesis, curiosa")[0] == ["curiosa", "curiosa-thesis"]
    with pytest.raises(ParameterError, match="unknown method 'nope'"):
        resolve_methods("curiosa,nope")
    if not learned_available():
        assert any("curiosa-learned" in n for n in notes)
        with pytest.raises(ParameterError, match="cannot run here"):
            resolve_methods("curiosa-learned")
    if PEER_ROWS:
        assert resolve_methods("ft")[0] == ["ft+adaptive", "ft+meanshift"]
        assert all("+" in r for r in resolve_methods("peers")[0])


def test_evaluate_batch_in_process():
    items = [
        ("0665", str(MINI / "images" / "0665.jpg"), str(MINI / "masks" / "0665.png")),
        ("bad", str(MINI / "images" / "missing.jpg"), str(MINI / "masks" / "0665.png")),
    ]
    out = evaluate_batch(items, ["curiosa"], 0.4)
    assert [im["stem"] for im in out["images"]] == ["0665"]
    assert len(out["errors"]) == 1 and "missing.jpg" in out["errors"][0]
    assert out["maps"]["curiosa"].n == 1
    sc = out["images"][0]["scores"]["curiosa"]
    assert _in_unit(sc["f"]) and sc["ms"] > 0


def test_evaluate_in_process_all_methods(tmp_path):
    res = evaluate(MINI, split="all", limit=2, workers=0, out=None, progress=False)
    rows = res.summary["rows"]
    assert "curiosa" in rows
    _check_summary(res.summary, rows, 2)
    if PEER_ROWS:
        # a peer's two rows share one map
        a, b = res.row("ft+adaptive"), res.row("ft+meanshift")
        assert a["map"]["mae"] == b["map"]["mae"]


def test_cli_evaluate_one_worker_writes_everything(tmp_path):
    from curiosa.cli import app

    out = tmp_path / "ev"
    methods = "curiosa,curiosa-thesis" + (",sr" if PEER_ROWS else "")
    r = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--dataset",
            str(MINI),
            "--split",
            "all",
            "--methods",
            methods,
            "--workers",
            "1",
            "--out",
            str(out),
            "--batch-size",
            "4",
            "--gallery",
            "2",
            "-q",
        ],
    )
    assert r.exit_code == 0, r.output
    for name in ("results.json", "results.md", "pr_curves.png", "gallery/index.html"):
        assert (out / name).is_file(), name
    s = json.loads((out / "results.json").read_text())
    rows = ["curiosa", "curiosa-thesis"] + (["sr+adaptive", "sr+meanshift"] if PEER_ROWS else [])
    _check_summary(s, rows, 6)
    assert s["run"]["mode"] == "LocalCluster" and s["run"]["n_workers"] == 1
    assert [im["stem"] for im in s["images"]] == ["0590", "0624", "0665", "0719", "0797", "0831"]
    md = (out / "results.md").read_text()
    assert "| curiosa |" in md and "thesis F" in md
    page = (out / "gallery" / "index.html").read_text()
    assert "Best 2" in page and "Worst 2" in page
    assert len(list((out / "gallery").glob("*_extraction.jpg"))) == 4
    mean_f = np.mean([im["scores"]["curiosa"]["f"] for im in s["images"]])
    assert s["methods"]["curiosa"]["thesis"]["f"] == pytest.approx(mean_f, abs=1e-4)


def test_two_workers_through_scheduler_address_match_in_process(tmp_path):
    kw = dict(split="test", methods="curiosa", batch_size=2, progress=False)
    with local_cluster(2) as cluster:
        two = evaluate(
            MINI, scheduler=cluster.scheduler_address, out=tmp_path / "two", gallery=1, **kw
        ).summary
    one = evaluate(MINI, workers=0, **kw).summary
    assert two["n_images"] == 5  # test split: all but the first sorted stem
    assert two["run"]["mode"] == "scheduler" and two["run"]["n_workers"] == 2
    f2 = [im["scores"]["curiosa"]["f"] for im in two["images"]]
    f1 = [im["scores"]["curiosa"]["f"] for im in one["images"]]
    assert f2 == f1
    assert two["methods"]["curiosa"]["map"]["mae"] == pytest.approx(
        one["methods"]["curiosa"]["map"]["mae"]
    )


def test_evaluate_rejects_bad_arguments():
    with pytest.raises(ParameterError, match="either workers or a scheduler"):
        evaluate(MINI, workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ParameterError, match="batch_size"):
        evaluate(MINI, batch_size=0)


def test_bench_saliency_writes_table_with_thesis_rows(tmp_path):
    from curiosa.cli import app

    data = tmp_path / "data"
    data.mkdir()
    for name in ("ECSSD", "SOD"):
        (data / name).symlink_to(MINI, target_is_directory=True)
    res = tmp_path / "results"
    args = [
        "bench",
        "saliency",
        "--data",
        str(data),
        "--workers",
        "0",
        "--limit",
        "2",
        "--methods",
        "curiosa",
        "--results",
        str(res),
        "-q",
    ]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    md = (res / "saliency.md").read_text()
    assert "nice -n 10" in md.splitlines()[5]  # the command to re-run, at the top
    assert "| learned p, MSRA-B 90 % test (Table 2) | 0.87 | 0.83 | 0.84 |" in md
    assert "## ECSSD, test split: 2 images (first 2 only)" in md
    assert "## SOD, all split: 2 images" in md
    data_json = json.loads((res / "saliency.json").read_text())
    assert [d["dataset"] for d in data_json["datasets"]] == ["ECSSD", "SOD"]
    (res / "saliency.md").unlink()
    r = CliRunner().invoke(
        app, ["bench", "saliency", "--report-only", "--data", str(data), "--results", str(res)]
    )
    assert r.exit_code == 0, r.output
    assert (res / "saliency.md").read_text() == md


def test_update_merges_rows_and_keeps_the_others(tmp_path):
    out = tmp_path / "ev"
    kw = dict(split="all", limit=3, workers=0, out=out, gallery=1, progress=False)
    first = evaluate(MINI, "curiosa,curiosa-thesis", **kw).summary
    second = evaluate(MINI, "curiosa", update=True, **kw).summary
    assert second["rows"] == ["curiosa", "curiosa-thesis"]
    assert second["row_runs"] == {"curiosa": 1, "curiosa-thesis": 0}
    assert second["methods"]["curiosa-thesis"] == first["methods"]["curiosa-thesis"]
    assert all(set(im["scores"]) == {"curiosa", "curiosa-thesis"} for im in second["images"])
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["row_runs"] == second["row_runs"]
    assert "Runs: " in (out / "results.md").read_text()
    with pytest.raises(ParameterError, match="different images"):
        evaluate(MINI, "curiosa", update=True, **dict(kw, limit=2))


def test_parallel_map_scatters_large_items_and_keeps_their_order():
    from curiosa.parallel import dask_client, parallel_map

    rng = np.random.default_rng(0)
    # 1 MB each: scattered, not in the graph. Whole numbers, so that every summation order
    # gives the same float: a scattered array may arrive unaligned, and numpy's SIMD sum
    # then rounds differently in the last digit.
    items = [rng.integers(0, 1000, (300, 400)).astype(float) for _ in range(5)]
    with dask_client(1) as client:
        got = parallel_map(np.sum, items, client=client, scatter=True, progress=False)
    assert got == [float(np.sum(a)) for a in items]


def test_parallel_map_prepares_each_item_just_before_sending_it():
    """``prepare`` builds each task's large argument in this process only when a slot of
    ``in_flight`` is free: never all at once (the cascade bench's negatives)."""
    import time

    from curiosa.parallel import dask_client, parallel_map

    def _sum_and_finish(item):  # local: pickled by value, for the worker process
        time.sleep(0.3)
        return float(np.sum(item[1])), time.time()

    made = {}

    def prepare(i):
        made[i] = time.time()
        return i, np.full((300, 400), float(i))  # 1 MB: scattered, not in the graph

    with dask_client(1) as client:
        got = parallel_map(_sum_and_finish, list(range(5)), client=client, scatter=True,
                           progress=False, prepare=prepare, in_flight=2)
    assert [v for v, _t in got] == [120000.0 * i for i in range(5)]
    finished = sorted(t for _v, t in got)
    # items 2.. were made only after an earlier task had finished, one per free slot
    assert all(made[i] >= finished[i - 2] for i in range(2, 5))
    assert made[1] < finished[0]  # the first two were sent together
    # in this process too, and the limit is checked
    assert [v for v, _t in parallel_map(_sum_and_finish, [3], workers=0, progress=False,
                                        prepare=prepare)] == [360000.0]
    with pytest.raises(ParameterError, match="in_flight"):
        parallel_map(_sum_and_finish, [1], workers=0, prepare=prepare, in_flight=0)
