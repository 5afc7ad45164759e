"""The learned attention scale: features, the GA-trained MLP, persistence, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import curiosa
from curiosa.attention import (
    P_GRID,
    AttentionError,
    AttentionScaleEstimator,
    estimate_p,
    estimator_available,
    segment_size_histogram,
)


def test_segment_size_histogram_bins():
    labels = np.zeros((100, 200), np.int32)  # 20 000 px
    labels[:, 100:] = 1  # two segments of about 1/2
    labels[0:10, 0:10] = 2  # 100 px = 1/200 -> [1/1000, 1/100)
    labels[10, 0] = 3  # 1 px = 1/20000, below 1/10000 -> left out
    labels[20:40, 0:20] = 4  # 400 px = 1/50 -> [1/100, 1/10)
    labels[50:53, 0:4] = 5  # 12 px = 6/10000 -> [1/10000, 1/1000)
    h = segment_size_histogram(labels)
    assert h.dtype == np.float32 and h.shape == (4,)
    np.testing.assert_allclose(h, np.array([2, 1, 1, 1]) / 5)


def test_estimator_learns_a_feature_dependent_p():
    """Images whose first bin is high want a large p, the others a small p."""
    rng = np.random.default_rng(0)
    n = 60
    big = rng.random(n) < 0.5
    feats = np.where(big[:, None], [0.7, 0.2, 0.1, 0.0], [0.05, 0.15, 0.4, 0.4])
    feats = feats + rng.normal(0, 0.02, feats.shape)
    best = np.where(big, 0.45, 0.25)
    table = np.exp(-((P_GRID[None, :] - best[:, None]) ** 2) / 0.002)
    est = AttentionScaleEstimator(population=40, generations=40, random_state=1)
    est.fit(feats, table)
    p = est.predict(feats)
    assert np.abs(p[big] - 0.45).mean() < 0.05 and np.abs(p[~big] - 0.25).mean() < 0.05
    curve = [g["best"] for g in est.fitness_curve_]
    assert all(b >= a for a, b in zip(curve, curve[1:], strict=False))  # elitism
    assert est.train_f_ > table[:, list(np.round(P_GRID, 2)).index(0.35)].mean()
    assert isinstance(est.predict(feats[0]), float)


def test_save_load_roundtrip_and_errors(tmp_path):
    est = AttentionScaleEstimator(population=10, generations=2)
    est.fit(np.full((5, 4), 0.25), np.ones((5, P_GRID.size)))
    est.save(tmp_path / "w.json")
    again = AttentionScaleEstimator.load(tmp_path / "w.json")
    np.testing.assert_array_equal(again.weights_, est.weights_)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(AttentionError, match="corrupt"):
        AttentionScaleEstimator.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(AttentionError, match="not a curiosa"):
        AttentionScaleEstimator.load(tmp_path / "other.json")
    with pytest.raises(AttentionError, match="not trained"):
        AttentionScaleEstimator().predict(np.zeros(4))
    with pytest.raises(curiosa.ParameterError, match="shape"):
        AttentionScaleEstimator().fit(np.zeros((3, 5)), np.zeros((3, P_GRID.size)))


def test_shipped_estimator_drives_extraction(fixtures_dir):
    assert estimator_available()
    img = curiosa.load_image(fixtures_dir / "images" / "sod_3096.jpg")
    p = estimate_p(img)
    assert 0.2 <= p <= 0.5
    ex = curiosa.extract(img, p=None)
    assert ex.p == pytest.approx(p)
    assert len(curiosa.extract_objects(img, p=None)) == len(ex.fragments)


def test_train_attention_cli(tmp_path, fixtures_dir):
    out = tmp_path / "att"
    proc = subprocess.run(
        [sys.executable, "-m", "curiosa", "train-attention", "--dataset", str(fixtures_dir),
         "--split", "all", "--workers", "0", "--generations", "3", "--population", "8",
         "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    est = AttentionScaleEstimator.load(out / "attention.json")
    assert est.meta_["images"] == 7
    table = json.loads((out / "f_table.json").read_text())
    assert len(table["f"]) == 7 and len(table["f"][0]) == P_GRID.size
    assert (out / "fitness.png").stat().st_size > 1000
    assert "learned p" in (out / "summary.md").read_text()
