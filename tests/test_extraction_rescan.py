"""Further looks of the extraction (``rescan``, issue 4): the segments selected so far are
inhibited and the rest is thresholded again against its own mean saliency."""

from __future__ import annotations

import numpy as np
import pytest

import curiosa
from curiosa.config import resolve_config
from curiosa.errors import ParameterError
from curiosa.extraction import fragments_from_map


def _two_objects():
    """A bright red disc that outshines a dull, smaller one on a grey ground."""
    img = np.full((240, 320, 3), 120, np.uint8)
    yy, xx = np.mgrid[:240, :320]
    img[(yy - 120) ** 2 + (xx - 100) ** 2 < 55**2] = (230, 20, 20)
    img[(yy - 120) ** 2 + (xx - 245) ** 2 < 25**2] = (150, 140, 110)
    return img


def test_a_second_look_finds_the_object_the_first_one_outshone():
    img = _two_objects()
    one = curiosa.extract_objects(img, config="robot-mbd", rescan=0)
    two = curiosa.extract_objects(img, config="robot-mbd")  # robot-mbd looks twice
    assert [f.bbox for f in one] == [(46, 66, 109, 109)]
    # the first look's fragment comes first and unchanged, the dull disc after it
    assert two[0].bbox == one[0].bbox and np.array_equal(two[0].mask, one[0].mask)
    assert len(two) == 2
    x, y, w, h = two[1].bbox
    assert abs(x + w / 2 - 245) <= 2 and abs(y + h / 2 - 120) <= 2 and 45 <= w <= 53


def _map(sal_small: float):
    """Segment 1: a salient 60 x 60 block; segment 2: a 30 x 30 block of saliency
    ``sal_small``; segment 0: the ground at 0.02."""
    labels = np.zeros((200, 300), np.int32)
    labels[40:100, 30:90] = 1
    labels[120:150, 200:230] = 2
    sal = np.full(labels.shape, 0.02, np.float32)
    sal[labels == 1] = 1.0
    sal[labels == 2] = sal_small
    return np.zeros((*labels.shape, 3), np.uint8), labels, sal


def test_rescan_thresholds_the_rest_against_its_own_mean():
    img, labels, sal = _map(0.1)
    cfg = resolve_config("robot-mbd", t_s=1.5, border_cut=1.0, rescan=0)
    # image mean ~0.1, so 0.1 < 1.5 x mean: one look keeps segment 1 alone
    frags, selected = fragments_from_map(img, labels, sal, cfg)
    assert [f.segments for f in frags] == [[1]]
    assert selected.sum() == 3600
    # without segment 1 the mean is ~0.025: 0.1 passes on the second look
    frags, selected = fragments_from_map(img, labels, sal, resolve_config(cfg, rescan=1))
    assert [f.segments for f in frags] == [[1], [2]]
    assert selected.sum() == 3600 + 900


def test_a_look_that_finds_nothing_new_adds_no_copy():
    # segment 2 passes the second look but is smaller than min_area: the grown selection
    # yields segment 1's fragment again, which is not added twice
    img, labels, sal = _map(0.1)
    cfg = resolve_config("robot-mbd", t_s=1.5, border_cut=1.0, min_area=0.02, rescan=2)
    frags, _ = fragments_from_map(img, labels, sal, cfg)
    assert [f.segments for f in frags] == [[1]]


@pytest.mark.parametrize("bad", [-1, 6, 1.0, True])
def test_rescan_must_be_a_small_whole_number(bad):
    with pytest.raises(ParameterError, match="rescan"):
        resolve_config("robot-mbd", rescan=bad)


def test_rescan_needs_the_adaptive_threshold():
    with pytest.raises(ParameterError, match="rescan needs threshold='adaptive'"):
        resolve_config("thesis", rescan=1)
