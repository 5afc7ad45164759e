"""Smoke test of ``curiosa bench speed`` (not a timed test)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from curiosa.bench import speed
from curiosa.cli import app
from curiosa.errors import DatasetError, ParameterError


def _dataset(root):
    rng = np.random.default_rng(1)
    for name, n in (("ECSSD", 2), ("SOD", 1)):
        folder = root / name / "images"
        folder.mkdir(parents=True)
        for k in range(n):
            img = np.full((150, 200, 3), 110, np.uint8)
            img[40:110, 60 + 20 * k : 140 + 20 * k] = (210, 40, 30)
            img = np.clip(img + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)
            Image.fromarray(img).save(folder / f"{k:04d}.png")
    return root


@pytest.mark.timeout(300)
def test_bench_speed_smoke(tmp_path):
    data = _dataset(tmp_path / "data")
    out = tmp_path / "results"
    result = CliRunner().invoke(
        app,
        ["bench", "speed", "--images", "1", "--repeats", "2", "--out", str(out),
         "--data", str(data), "--sizes", "80x60,160x120", "--quiet"],
    )
    assert result.exit_code == 0, result.output
    report = json.loads((out / "speed.json").read_text())
    names = set(report["results"])
    expected = {f"curiosa.{c}.{s}" for c in ("default", "thesis")
                for s in ("sirgb", "saliency", "segmentation", "extraction", "whole")}
    expected |= {f"peer.{n}" for n in ("frequency_tuned", "spectral_residual", "fine_grained",
                                       "histogram_contrast", "region_contrast",
                                       "minimum_barrier")}
    expected |= {"seg.felzenszwalb", "seg.slic", "seg.meanshift_filter",
                 "pipeline.ft_meanshift"}
    assert expected <= names
    for name in expected:
        for size in ("80x60", "160x120"):
            st = report["results"][name]["sizes"][size]
            assert st["median_ms"] > 0 and st["p10_ms"] <= st["p90_ms"]
            assert len(st["per_image"]) == 1
    assert report["protocol"]["repeats"] == 2
    assert report["machine"]["versions"]["opencv"].startswith("5.")
    for cname in ("default", "thesis"):
        s = report["summary"][cname]
        assert s["speedup_vs_ft_meanshift_160x120"] > 0
        assert s["peak_extra_memory_640x480_mb"] > 0
    assert set(report["memory"]) == {"curiosa.default.whole", "curiosa.thesis.whole",
                                      "pipeline.ft_meanshift"}
    md = (out / "speed.md").read_text()
    assert "FT map + mean-shift extraction" in md and "160x120" in md
    assert (out / "speed.png").stat().st_size > 1000


def test_pick_images(tmp_path):
    data = _dataset(tmp_path / "data")
    picked = speed.pick_images(data, 3)
    assert [p.parent.parent.name for p in picked] == ["ECSSD", "ECSSD", "SOD"]
    with pytest.raises(DatasetError, match="holds 2"):
        speed.pick_images(data, 6)
    with pytest.raises(DatasetError, match="not a folder"):
        speed.pick_images(tmp_path / "nowhere", 1)


def test_bad_sizes_option():
    from curiosa.commands.bench_speed import _parse_sizes

    assert _parse_sizes("320x240, 640X480") == ((320, 240), (640, 480))
    with pytest.raises(ParameterError):
        _parse_sizes("320by240")
    with pytest.raises(ParameterError):
        _parse_sizes("8x8")
