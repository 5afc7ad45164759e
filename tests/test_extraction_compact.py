"""Sprawling fragments cut to their compact cores (``compact``, issue 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import curiosa
from curiosa.config import resolve_config
from curiosa.extraction import _compact, _fragments_from_selection, _solidity
from curiosa.scenes import mask_iou

FIX = Path(__file__).parent / "fixtures" / "sim_cloth"


def _tendril():
    """A 40 x 40 block (segment 1) with a 3-pixel-thin strip (segment 2) running off it,
    as a stretch of a salient table cloth that passed the threshold beside an object."""
    labels = np.zeros((80, 200), np.int32)
    labels[20:60, 10:50] = 1
    labels[38:41, 50:190] = 2
    sal = np.where(labels > 0, 0.9, 0.0).astype(np.float32)
    return labels, sal


def _dumbbell():
    """Two blocks (segments 1 and 3) joined by a thin bridge (segment 2)."""
    labels = np.zeros((80, 200), np.int32)
    labels[20:60, 10:50] = 1
    labels[38:41, 50:150] = 2
    labels[15:65, 150:195] = 3
    sal = np.where(labels > 0, 0.9, 0.0).astype(np.float32)
    return labels, sal


def _fragments(labels, sal, **params):
    img = np.zeros((*labels.shape, 3), np.uint8)
    keep = np.ones(int(labels.max()) + 1, bool)
    keep[0] = False
    cfg = resolve_config("default", min_area=0.02, **params)
    return _fragments_from_selection(img, labels, sal, keep, cfg)[0]


def test_solidity_of_a_block_and_of_a_block_with_a_tendril():
    labels, _ = _tendril()
    assert _solidity(labels == 1) == pytest.approx(1.0, abs=0.05)
    assert _solidity(labels > 0) < 0.6


def test_a_tendril_falls_away_and_the_block_keeps_its_segment_outline():
    labels, sal = _tendril()
    off = _fragments(labels, sal)
    assert len(off) == 1 and off[0].segments == [1, 2]
    on = _fragments(labels, sal, compact=0.2)
    assert len(on) == 1
    assert on[0].segments == [1]
    assert (on[0].mask == (labels == 1)).all()  # the segment, not a rounded opening
    assert on[0].area == 1600 and on[0].bbox == (10, 20, 40, 40)


def test_a_lone_core_holding_most_of_the_fragment_keeps_it_whole():
    """The block holds 1600 of the 2020 pixels (79 %): with ``compact_keep`` below that the
    opening only trimmed a rim, and the fragment stays as the segmentation made it."""
    labels, sal = _tendril()
    kept = _fragments(labels, sal, compact=0.2, compact_keep=0.75)
    assert len(kept) == 1 and kept[0].segments == [1, 2]
    assert _fragments(labels, sal, compact=0.2, compact_keep=0.85)[0].segments == [1]
    # two cores are never kept whole, whatever their share
    labels, sal = _dumbbell()
    on = _fragments(labels, sal, compact=0.2, compact_keep=0.05)
    assert sorted(f.segments for f in on) == [[1], [3]]


def test_two_blocks_on_a_bridge_become_two_fragments():
    labels, sal = _dumbbell()
    on = _fragments(labels, sal, compact=0.2)
    assert sorted(f.segments for f in on) == [[1], [3]]
    assert len(_fragments(labels, sal)) == 1


def test_a_compact_fragment_is_left_as_it_is():
    labels, sal = _tendril()
    labels[labels == 2] = 0  # the block alone
    sal[labels == 0] = 0
    m = labels == 1
    assert _compact(m, labels, 0.2, 0.75, 10.0) is None
    off, on = _fragments(labels, sal), _fragments(labels, sal, compact=0.2)
    assert len(on) == 1 and (on[0].mask == off[0].mask).all()


def test_solidity_gate_decides_which_fragments_are_opened():
    labels, sal = _tendril()
    # a gate below the fragment's solidity leaves it whole
    low = _solidity(labels > 0) - 0.05
    assert len(_fragments(labels, sal, compact=0.2, compact_solidity=low)[0].segments) == 2


@pytest.mark.parametrize("field, bad", [("compact", -0.1), ("compact", 0.5),
                                        ("compact_solidity", 0.0),
                                        ("compact_solidity", 1.5),
                                        ("compact_keep", 0.0), ("compact_keep", 1.2)])
def test_compact_parameters_are_checked(field, bad):
    with pytest.raises(curiosa.ParameterError, match=field):
        resolve_config("default", **{field: bad})


def test_presets():
    for name in ("default", "thesis", "robot", "robot-mbd"):
        assert resolve_config(name).compact == 0
    assert resolve_config("tabletop").compact > 0
    # tabletop is default otherwise: the photographs' figures stand for it
    assert resolve_config("tabletop", compact=0.0) == resolve_config("default")


def test_a_ball_on_a_photograph_table_cloth_comes_out_alone():
    """A frame of the simulator's benchmark (seed 2, a tuning seed): a ball on a table
    covered with a photograph. ``default`` returns the ball merged with its shadow and a
    dark stretch of the cloth, ``tabletop`` the ball alone."""
    img = curiosa.load_image(FIX / "frame.png")
    target = curiosa.load_image(FIX / "target.png")[..., 0] >= 128
    merged = curiosa.extract_objects(img, 0.4, config="default")
    assert max((mask_iou(f.mask, target) for f in merged), default=0.0) < 0.45
    alone = curiosa.extract_objects(img, 0.4, config="tabletop")
    assert max(mask_iou(f.mask, target) for f in alone) >= 0.9
