"""The parameter search keeps every figure and never looks at the test split."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from curiosa.datasets import load_dataset
from curiosa.fitting import coordinate_search, score_configs, write_search


def test_coordinate_search_improves_or_keeps_and_records(tmp_path, fixtures_dir):
    ds = load_dataset(fixtures_dir).split("all")
    pairs = [(str(ds[i][0]), str(ds[i][1])) for i in range(3)]
    space = {"delta": [5.0, 15.0, 60.0], "t_s": [1.0, 1.4, 3.0]}
    rec = coordinate_search(pairs, "default", space=space, rounds=2, workers=0, progress=False)
    assert rec["best_f"] >= rec["start_f"]
    assert rec["images"] == 3
    first = rec["steps"][0]
    assert first["parameter"] == "delta" and first["values"] == [5.0, 15.0, 60.0]
    assert len(first["f"]) == 3 and all(0 <= f <= 1 for f in first["f"])
    # the chosen value is the argmax of its sweep
    assert first["chosen"] == first["values"][first["f"].index(max(first["f"]))]
    js, md = write_search(rec, tmp_path, "default")
    assert json.loads(js.read_text())["best"]["delta"] in (5.0, 15.0, 60.0, rec["start"]["delta"])
    assert "| 1 | delta |" in md.read_text()


def test_score_configs_matches_extraction(fixtures_dir):
    import numpy as np

    import curiosa
    from curiosa.config import DEFAULT
    from curiosa.metrics import thesis_prf

    ds = load_dataset(fixtures_dir).split("all")
    img_path, mask_path = ds[0]
    from dataclasses import asdict

    f = score_configs((str(img_path), str(mask_path), [asdict(DEFAULT)], 0.4))[0]
    image, mask = ds.pair(0)
    pred = np.zeros(mask.shape, bool)
    for fr in curiosa.extract_objects(image, 0.4):
        pred |= fr.mask
    assert f == pytest.approx(thesis_prf(pred, mask).f)


def test_cli_refuses_test_split(fixtures_dir):
    proc = subprocess.run(
        [sys.executable, "-m", "curiosa", "fit-params", "--dataset", str(fixtures_dir),
         "--split", "test"], capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and "never searches the test split" in proc.stderr


def test_cache_keys_cover_every_field():
    """A field missing from both cache keys would be silently ignored by the search."""
    from dataclasses import fields

    from curiosa.config import PerceptionConfig
    from curiosa.fitting import SALIENCY_FIELDS, SEGMENTATION_FIELDS

    selection_only = {"border_cut", "min_area", "t_s", "t_var", "threshold", "split", "compact",
                      "compact_solidity", "compact_keep", "rescan"}
    names = {f.name for f in fields(PerceptionConfig)}
    assert names == set(SEGMENTATION_FIELDS) | set(SALIENCY_FIELDS) | selection_only
