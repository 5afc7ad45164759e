"""Incremental fragment grouping (Algorithm 1): known answers on COIL views."""

from __future__ import annotations

import numpy as np
import pytest
from objects_support import OBJ_IDS, STREAM, fragment, view

from curiosa.errors import ParameterError
from curiosa.grouping import FragmentGrouper, describe_crop, measures


def test_descriptor_histograms_are_normalised_and_masked():
    crop, mask = view(16, 0)
    d = describe_crop(crop, mask)
    assert d.chroma.shape == (32, 32) and d.lhist.shape == (32,)
    assert d.chroma.sum() == pytest.approx(1.0, abs=1e-5)
    assert d.lhist.sum() == pytest.approx(1.0, abs=1e-5)
    assert d.area == mask.sum()
    # painting the background another colour changes nothing: only mask pixels count
    other = crop.copy()
    other[~mask] = (0, 255, 0)
    d2 = describe_crop(other, mask)
    np.testing.assert_allclose(d2.chroma, d.chroma)
    assert d2.uniformity == pytest.approx(d.uniformity)


def test_measures_of_identical_fragment_are_zero():
    crop, mask = view(1, 0)
    d = describe_crop(crop, mask)
    c = measures(d, d.area, d.log_aspect, d.chroma, d.uniformity)
    np.testing.assert_allclose(c, [1.0, 0.0, 0.0, 0.0], atol=1e-6)


def test_uniform_colour_measures_known_values():
    red = np.zeros((20, 40, 3), np.uint8)
    red[:] = (200, 0, 0)
    blue = np.zeros((40, 20, 3), np.uint8)
    blue[:] = (0, 0, 200)
    dr, db = describe_crop(red), describe_crop(blue)
    c = measures(db, dr.area, dr.log_aspect, dr.chroma, dr.uniformity)
    assert c[0] == pytest.approx(1.0)  # same area
    assert c[1] == pytest.approx(abs(np.log(2.0) - np.log(0.5)))
    assert c[2] == pytest.approx(1.0)  # disjoint chromaticities
    assert c[3] == pytest.approx(0.0)  # both single-bin l histograms: U = 1
    assert dr.uniformity == pytest.approx(1.0)


def test_same_object_groups_together_different_objects_apart():
    g = FragmentGrouper()
    truth = {}
    # interleaved stream: each image shows the three objects at one view angle
    for a in STREAM:
        frags = [fragment(o, a) for o in OBJ_IDS]
        ids = g.partial_fit(frags, image_id=f"view{a}")
        for o, gid in zip(OBJ_IDS, ids, strict=True):
            truth.setdefault(o, set()).add(gid)
    assert len(g) == 3
    assert all(len(v) == 1 for v in truth.values())
    assert len(set.union(*truth.values())) == 3
    assert sorted(len(x) for x in g.groups_) == [5, 5, 5]


def test_one_fragment_per_group_per_image():
    g = FragmentGrouper()
    g.partial_fit([fragment(1, 0)], "a")
    # two near-identical views in one image: the second cannot join the same group
    ids = g.partial_fit([fragment(1, 20), fragment(1, 20)], "b")
    assert ids[0] == 0 and ids[1] != 0
    assert len(g.group(0).members) == 2


def test_nearest_group_wins_and_new_group_otherwise():
    g = FragmentGrouper()
    g.partial_fit([fragment(1, 0)], "a")
    g.partial_fit([fragment(19, 0)], "b")
    assert len(g) == 2
    assert g.predict([fragment(19, 20)]) == [1]
    assert g.predict([fragment(1, 20)]) == [0]
    # something unlike both founds a new group
    blue = np.zeros((30, 60, 3), np.uint8)
    blue[:] = (10, 40, 220)
    assert g.predict([(blue, None)]) == [-1]
    assert g.partial_fit([(blue, None)], "c") == [2]


def test_summary_is_median_area_and_mean_histogram():
    g = FragmentGrouper(t_area=100)
    f1, f2, f3 = fragment(16, 0), fragment(16, 20), fragment(16, 40)
    g.fit([([f1], 1), ([f2], 2), ([f3], 3)])
    grp = g.group(0)
    assert len(grp) == 3
    assert grp.area == pytest.approx(np.median([f1.area, f2.area, f3.area]))
    mean = np.mean([m.descriptor.chroma for m in grp.members], axis=0)
    np.testing.assert_allclose(grp.chroma, mean, atol=1e-6)
    assert grp.members[0].crop is not None and grp.members[0].mask.dtype == bool


def test_thresholds_are_configurable_and_checked():
    strict = FragmentGrouper(t_chroma=0.01)
    strict.partial_fit([fragment(1, 0)], "a")
    strict.partial_fit([fragment(1, 40)], "b")
    assert len(strict) == 2
    with pytest.raises(ParameterError):
        FragmentGrouper(t_area=1.0)
    with pytest.raises(ParameterError):
        FragmentGrouper(t_chroma=0.0)
    with pytest.raises(ParameterError):
        describe_crop(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), bool))
