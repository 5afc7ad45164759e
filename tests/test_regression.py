"""Regression on real photographs (ECSSD and SOD samples in tests/fixtures).

The golden file records what the pipeline produced when the defaults were last chosen
(tests/make_golden.py regenerates it after a deliberate change).
"""

from __future__ import annotations

import json

import pytest
from make_golden import FIX, measure


@pytest.fixture(scope="module")
def measured():
    return measure()


@pytest.fixture(scope="module")
def golden():
    return json.loads((FIX / "golden.json").read_text())


def test_every_fixture_measured(measured, golden):
    assert sorted(measured) == sorted(golden)


@pytest.mark.parametrize("config", ["default", "thesis"])
def test_outputs_match_golden(measured, golden, config):
    for name, rec in golden.items():
        got, want = measured[name][config], rec[config]
        assert got["fragments"] == want["fragments"], name
        assert got["f"] == pytest.approx(want["f"], abs=0.02), name
        assert got["segments"] == pytest.approx(want["segments"], rel=0.05, abs=2), name
        assert got["saliency_mean"] == pytest.approx(want["saliency_mean"], abs=0.01), name


def test_default_map_prefers_the_object(measured):
    """On most fixtures the default map is clearly brighter on the ground-truth object
    (ecssd_0719, a dark robe in a dark room, is a known failure)."""
    good = [
        name
        for name, rec in measured.items()
        if rec["default"]["saliency_on_object"] > 1.1 * rec["default"]["saliency_off_object"]
    ]
    assert len(good) >= len(measured) - 1, sorted(set(measured) - set(good))


def test_default_beats_thesis_on_fixtures(measured):
    mean = {
        c: sum(r[c]["f"] for r in measured.values()) / len(measured)
        for c in measured[next(iter(measured))]
    }
    assert mean["default"] > mean["thesis"]
