"""Colour words on real COIL-100 views (fixtures), the baselines, and the CLI commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from semantics_support import make_object, make_world
from typer.testing import CliRunner

from curiosa import load_image, segment
from curiosa.cli import app
from curiosa.semantics import WordLearner
from curiosa.semantics.baselines import (
    CentroidBaseline,
    CooccurrenceBaseline,
    PrototypeOracle,
)
from curiosa.semantics.coil import (
    image_features,
    lab_to_rgb,
    load_tags,
    merge_clusters,
    rgb_to_lab,
    segment_features,
)
from curiosa.semantics.experiments import load_wcs

COIL = Path(__file__).parent / "fixtures" / "coil"
TAGS = {3: "yellow", 74: "yellow", 83: "yellow", 38: "red", 93: "red", 22: "white",
        57: "white", 97: "white", 24: "red white", 45: "red white"}
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="module")
def coil_feats():
    return {n: image_features(load_image(COIL / f"obj{n}__0.png")) for n in TAGS}


def test_background_is_dropped(coil_feats):
    img = load_image(COIL / "obj3__0.png")
    labels = segment(img, delta=12)
    lab, area = segment_features(img, labels)
    assert area.sum() < 0.6 * img.shape[0] * img.shape[1]  # the black turntable is gone
    for n, (x, w) in coil_feats.items():
        assert len(x) > 0 and abs(w.sum() - 1) < 1e-9
        big = w > 0.2
        # no large near-black feature: the background never becomes "black"
        assert not np.any((x[big, 0] < 20) & (np.hypot(x[big, 1], x[big, 2]) < 12)), n


def test_colour_conversion_roundtrip():
    rgb = np.array([[255, 0, 0], [0, 0, 0], [255, 255, 255], [20, 160, 60]])
    assert np.abs(lab_to_rgb(rgb_to_lab(rgb)).astype(int) - rgb).max() <= 1
    assert rgb_to_lab(np.array([255, 255, 255]))[0] == pytest.approx(100, abs=0.01)


def test_merge_clusters_keeps_area():
    lab = np.array([[50, 0, 0], [52, 0, 0], [50, 60, 40]], float)
    c, w = merge_clusters(lab, np.array([3.0, 1.0, 2.0]), merge=8)
    assert len(c) == 2 and w.sum() == 6 and c[0, 0] == pytest.approx(50.5)


def test_learns_colours_from_real_views(coil_feats, tmp_path):
    wl = WordLearner(population=16, generations=20, patience=8, seed=0)
    train = [3, 74, 38, 22, 57, 24]
    for n in train:
        x, w = coil_feats[n]
        wl.observe(x, TAGS[n].split(), w)
    wl.fit()
    assert set(wl.words_) == {"red", "white", "yellow"}
    said = {n: sorted(t for t, _ in wl.describe(*coil_feats[n])) for n in (83, 93, 97)}
    assert said[83] == ["yellow"] and said[93][:1] == ["red"]
    assert "white" in said[97]
    # the CLI reads the learner back and names the colours of unseen images
    p = wl.save(tmp_path / "w.json")
    runner = CliRunner()
    imgs = [str(COIL / "obj83__0.png"), str(COIL / "obj97__0.png")]
    r = runner.invoke(app, ["describe", *imgs, "--learner", str(p)])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 2 and lines[0].split("\t") == [imgs[0], "yellow"]
    r = runner.invoke(app, ["describe", imgs[0], "--learner", str(p), "--json"])
    rec = json.loads(r.output.strip())
    assert rec["path"] == imgs[0] and 0 < rec["words"]["yellow"] <= 1


def test_describe_from_memory(tmp_path):
    mem_mod = pytest.importorskip("curiosa.memory")
    from curiosa.commands.words import _save

    wl = WordLearner(population=10, generations=5, seed=0)
    for x, w, words in make_world(0, 10):
        wl.observe(x, words, w)
    wl.fit()
    mem = tmp_path / "mem.sqlite"
    _save({"colour": wl}, tmp_path, mem)
    with mem_mod.Memory(mem) as m:
        back = WordLearner.from_bytes(m.get_artifact("words/colour"))
        assert set(wl.words_) <= set(m.words())
    assert back.to_bytes() == wl.to_bytes()
    runner = CliRunner()
    r = runner.invoke(app, ["describe", str(COIL / "obj3__0.png"), "--memory",
                            str(tmp_path / "none.sqlite")])
    assert r.exit_code != 0


def test_baselines_on_synthetic_world():
    world = make_world(0, 24)
    rng = np.random.default_rng(3)
    protos = {"red": (45, 60, 40), "green": (50, -45, 30), "blue": (35, 10, -45),
              "yellow": (80, -5, 75), "white": (90, 0, 0)}
    for model in (CentroidBaseline(), CooccurrenceBaseline(n_codes=12),
                  PrototypeOracle(prototypes=protos)):
        for x, w, words in world:
            model.observe(x, words, w)
        model.fit()
        x, w = make_object(rng, ["red"])
        said = model.describe(x, w)
        assert isinstance(said, list)
        if isinstance(model, PrototypeOracle):
            assert [t for t, _ in said] == ["red"]


@pytest.mark.skipif(not (SHARED / "coil100" / "tags-train.csv").is_file(),
                    reason="shared COIL tags not available")
def test_tags_and_wcs_load():
    tags = load_tags(SHARED / "coil100")
    assert len(tags) == 38 and tags[0].number == 3 and tags[0].colours == ("yellow",)
    assert tags[0].temperature == ("warm",)
    wcs = load_wcs(SHARED / "wcs")
    assert wcs["lab"].shape == (330, 3) and wcs["row"].max() == 9 and wcs["col"].max() == 40


def test_describe_cli_errors(tmp_path):
    from curiosa.cli import main

    wl = WordLearner(population=10, generations=5, seed=0)
    for x, w, words in make_world(0, 8):
        wl.observe(x, words, w)
    p = wl.fit().save(tmp_path / "w.json")
    import sys

    for args in (["describe", str(tmp_path / "missing.png"), "--learner", str(p)],
                 ["describe", str(COIL / "obj3__0.png"), "--learner", str(p), "--task", "x"]):
        old = sys.argv
        sys.argv = ["curiosa", *args]
        try:
            with pytest.raises(SystemExit) as ei:
                main()
        finally:
            sys.argv = old
        assert ei.value.code == 2
