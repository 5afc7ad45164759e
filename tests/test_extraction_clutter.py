"""Extraction in clutter: components that join several objects are split (issue 4)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from objects_support import background, view

import curiosa
from curiosa.config import resolve_config
from curiosa.extraction import _fragments_from_selection, _split, extract_objects
from curiosa.scenes import mask_iou


def _paste(img, obj, x, y, side):
    crop, mask = view(obj, 0)
    h, w = mask.shape
    s = side / max(h, w)
    size = (round(w * s), round(h * s))
    c = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
    m = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    out = img.copy()
    full = np.zeros(img.shape[:2], bool)
    out[y : y + size[1], x : x + size[0]][m] = c[m]
    full[y : y + size[1], x : x + size[0]] = m
    return out, full, size[0]


def _touching_pair(a: int, b: int):
    """COIL objects ``a`` and ``b`` pasted side by side (touching) onto a SOD photograph."""
    img, _ = background(0)
    img, ma, wa = _paste(img, a, 60, 20, 100)
    img, mb, _ = _paste(img, b, 60 + wa - 4, 30, 90)
    return img, ma & ~mb, mb


@pytest.mark.parametrize("a, b", [(1, 19), (19, 1)])
def test_touching_coil_objects_come_out_as_two_fragments(a, b):
    img, ma, mb = _touching_pair(a, b)
    frags = extract_objects(img, 0.4, config="robot-mbd")
    assert max(mask_iou(f.mask, ma) for f in frags) >= 0.8
    assert max(mask_iou(f.mask, mb) for f in frags) >= 0.8
    # the split's parts do not overlap (a second look's fragments may overlap the first's)
    first = extract_objects(img, 0.4, config="robot-mbd", rescan=0)
    assert max(mask_iou(f.mask, mb) for f in first) >= 0.8
    total = np.sum([f.mask for f in first], axis=0)
    assert total.max() == 1
    # without the split the two objects leave the image as one fragment
    merged = extract_objects(img, 0.4, config="robot-mbd", split=0.0)
    assert max(mask_iou(f.mask, mb) for f in merged) < 0.5


def _ladder():
    """Three segments in a row: two salient blocks joined by a less salient bridge."""
    labels = np.zeros((60, 100), np.int32)
    sal = np.zeros((60, 100), np.float32)
    labels[10:50, 5:40], sal[10:50, 5:40] = 1, 0.9
    labels[25:35, 40:60], sal[25:35, 40:60] = 2, 0.5
    labels[10:50, 60:95], sal[10:50, 60:95] = 3, 0.8
    return labels, sal


def test_split_cuts_at_the_saliency_valley_and_shares_out_the_bridge():
    labels, sal = _ladder()
    seg_mean = np.array([0.0, 0.9, 0.5, 0.8])
    m = labels > 0
    parts = _split(m, labels, seg_mean, 1.15, 100.0)
    assert len(parts) == 2
    assert np.logical_xor(*parts).sum() == m.sum()  # every pixel in exactly one part
    left = next(p for p in parts if p[30, 10])
    assert left[30:35, 40:49].all() and not left[30, 55:].any()


def test_split_leaves_one_object_whole():
    labels, sal = _ladder()
    seg_mean = np.array([0.0, 0.9, 0.85, 0.8])  # no valley: one object
    m = labels > 0
    parts = _split(m, labels, seg_mean, 1.15, 100.0)
    assert len(parts) == 1 and (parts[0] == m).all()


def test_split_ignores_parts_smaller_than_min_area():
    labels, sal = _ladder()
    seg_mean = np.array([0.0, 0.9, 0.5, 0.8])
    m = labels > 0
    assert len(_split(m, labels, seg_mean, 1.15, 35 * 40)) == 1


def test_split_off_keeps_the_component_and_on_splits_it():
    labels, sal = _ladder()
    img = np.zeros((60, 100, 3), np.uint8)
    keep = np.array([False, True, True, True])
    off = resolve_config("robot", split=0.0, min_area=0.05)
    on = resolve_config("robot", split=1.15, min_area=0.05)
    assert len(_fragments_from_selection(img, labels, sal, keep, off)[0]) == 1
    frags, _ = _fragments_from_selection(img, labels, sal, keep, on)
    assert len(frags) == 2
    assert sorted(f.segments for f in frags) == [[1, 2], [2, 3]]
    assert all(f.area == f.mask.sum() for f in frags)


@pytest.mark.parametrize("bad", [0.5, 1.0, -1.0])
def test_split_factor_is_checked(bad):
    with pytest.raises(curiosa.ParameterError, match="split"):
        resolve_config("robot", split=bad)


def test_only_robot_mbd_splits():
    assert resolve_config("default").split == 0 and resolve_config("thesis").split == 0
    assert resolve_config("robot").split == 0 and resolve_config("robot-mbd").split > 1
