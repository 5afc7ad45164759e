"""Incremental fragment grouping (Algorithm 1): known answers on COIL views."""

from __future__ import annotations

import numpy as np
import pytest
from objects_support import OBJ_IDS, STREAM, fragment, view

from curiosa.errors import ParameterError
from curiosa.grouping import (
    Descriptor,
    FragmentGrouper,
    Group,
    Member,
    describe_crop,
    link_groups,
    measures,
    merge_groups,
)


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


def _view_group(gid: int, obj: int, angles) -> Group:
    g = Group(gid)
    for a in angles:
        crop, mask = view(obj, a)
        g.add(Member(describe_crop(crop, mask), f"obj{obj}-{a}", crop, mask))
    return g


def _split_views() -> list[Group]:
    """Each of the three objects' views split into two groups (as the four classifiers
    split an object's views): ids 2k and 2k + 1 for OBJ_IDS[k]."""
    return [_view_group(2 * k + half, o, angles) for k, o in enumerate(OBJ_IDS)
            for half, angles in enumerate(((0, 10, 20), (30, 40)))]


def test_link_groups_joins_the_groups_of_one_object_by_their_keypoint_detectors():
    from curiosa.detectors.keypoints import KeypointDetector

    groups = _split_views()
    det = KeypointDetector("sift", budget_ms=None, exclusive=None)
    for g in groups:
        det.fit_object(g.id, [m.crop for m in g.members], [m.mask for m in g.members])
    fired = []

    def detect(crop, gid):
        labels = [d.label for d in det.detect(crop, exclude=[gid])]
        fired.append(labels)
        return labels

    comps = link_groups(groups, detect)
    det.close()
    assert sorted(map(sorted, comps)) == [[0, 1], [2, 3], [4, 5]]
    assert len(fired) == 3 * 3 + 3 * 2  # every fragment of these small groups
    # the components with the most fragments first, and in each the largest group first
    assert [len(c) for c in comps] == [2, 2, 2] and all(c[0] % 2 == 0 for c in comps)


def test_link_groups_needs_close_colours_as_well_as_a_detection():
    groups = _split_views()
    every = lambda crop, gid: [g.id for g in groups]  # noqa: E731  a detector firing on all
    # colours decide: each object's two halves are close, the three objects far apart
    assert sorted(map(sorted, link_groups(groups, every))) == [[0, 1], [2, 3], [4, 5]]
    assert sorted(map(sorted, link_groups(groups, every, max_chroma=1.0))) == [
        [0, 1, 2, 3, 4, 5]]
    # no detection, no link; ids the groups do not know are ignored
    assert sorted(map(sorted, link_groups(groups, lambda crop, gid: [99]))) == [
        [0], [1], [2], [3], [4], [5]]
    # per_group: fragments looked at per group
    seen = []
    link_groups(groups, lambda crop, gid: seen.append(crop) or [], per_group=1)
    assert len(seen) == len(groups)


def test_merge_groups_keeps_every_member_and_summarises_them_all():
    a, b = _view_group(7, 16, (0, 10, 20)), _view_group(3, 16, (30, 40))
    m = merge_groups([b, a])
    assert m.id == 7 and len(m) == 5 and len(a) == 3 and len(b) == 2
    assert m.image_ids == a.image_ids | b.image_ids
    mean = np.mean([x.descriptor.chroma for x in a.members + b.members], axis=0)
    np.testing.assert_allclose(m.chroma, mean, atol=1e-6)
    assert merge_groups([a, b], group_id=3).id == 3


def test_link_and_merge_refuse_bad_input():
    groups = _split_views()
    with pytest.raises(ParameterError, match="max_chroma"):
        link_groups(groups, lambda crop, gid: [], max_chroma=0.0)
    with pytest.raises(ParameterError, match="per_group"):
        link_groups(groups, lambda crop, gid: [], per_group=0)
    with pytest.raises(ParameterError, match="at least one group"):
        merge_groups([])


def test_the_bench_merges_each_objects_linked_groups_into_one():
    from curiosa.detectors.keypoints import KeypointDetector
    from curiosa.objects_bench import _linked_groups

    grouper = FragmentGrouper()
    det = KeypointDetector("sift", budget_ms=None)
    for g in _split_views():
        for m in g.members:
            grouper.restore_member(g.id, m)
        det.fit_object(g.id, [m.crop for m in g.members], [m.mask for m in g.members])
    big = {2 * k + half: o for k, o in enumerate(OBJ_IDS) for half in (0, 1)}
    merged, chosen, report = _linked_groups(grouper, big, det)
    assert det.exclusive == 0.5  # the detector is left as it was
    # one merged group per object, named by its largest group, no part left beside it
    assert chosen == {0: OBJ_IDS[0], 2: OBJ_IDS[1], 4: OBJ_IDS[2]}
    assert sorted(g.id for g in merged.groups_) == [0, 2, 4]
    assert all(len(merged.group(g)) == 5 for g in chosen)
    assert merged.group(2).image_ids == grouper.group(2).image_ids | grouper.group(3).image_ids
    assert report["linked_sets"] == 3 and report["sets_of_several_objects"] == 0
    assert report["fragments_per_object"][str(OBJ_IDS[1])] == {
        "largest_group": 3, "linked_set": 5, "groups": 2}
    # a set holding two objects' groups goes to the one with most fragments in it; the
    # other keeps its largest set elsewhere, or none
    big[1] = OBJ_IDS[2]
    _m, chosen, report = _linked_groups(grouper, big, det)
    assert report["sets_of_several_objects"] == 1
    assert chosen[0] == OBJ_IDS[0] and report["fragments_per_object"][str(OBJ_IDS[0])][
        "linked_set"] == 3


def test_the_bench_keeps_every_linked_set_for_the_loops_rule():
    """``every_set``: an object whose groups did not link keeps a cascade per set, each
    named by its own largest group; without it only the object's largest set is kept."""
    from curiosa.detectors.keypoints import KeypointDetector
    from curiosa.objects_bench import _linked_groups

    grouper = FragmentGrouper()
    det = KeypointDetector("sift", budget_ms=None)
    for g in _split_views():
        for m in g.members:
            grouper.restore_member(g.id, m)
        if g.id < 4:  # the third object's halves get no detector: nothing links them
            det.fit_object(g.id, [m.crop for m in g.members], [m.mask for m in g.members])
    big = {2 * k + half: o for k, o in enumerate(OBJ_IDS) for half in (0, 1)}
    _m, chosen, _r = _linked_groups(grouper, big, det)
    assert chosen == {0: OBJ_IDS[0], 2: OBJ_IDS[1], 4: OBJ_IDS[2]}
    merged, every, report = _linked_groups(grouper, big, det, every_set=True)
    assert every == {0: OBJ_IDS[0], 2: OBJ_IDS[1], 4: OBJ_IDS[2], 5: OBJ_IDS[2]}
    assert sorted(g.id for g in merged.groups_) == [0, 2, 4, 5]
    assert [len(merged.group(g)) for g in (0, 2, 4, 5)] == [5, 5, 3, 2]
    assert report["linked_sets"] == 4 and report["sets_of_several_objects"] == 0


def test_grouper_for_a_configuration():
    from curiosa.config import resolve_config
    from curiosa.grouping import grouper_for

    assert grouper_for("robot-mbd").get_params() == {
        **FragmentGrouper().get_params(), "t_chroma": 0.25, "t_area": 2.0}
    assert grouper_for("tabletop").get_params() == grouper_for("thesis").get_params() == (
        FragmentGrouper().get_params())
    assert grouper_for(resolve_config("robot-mbd")).t_chroma == 0.35  # no name, no choice
    assert grouper_for("robot-mbd", t_chroma=0.3, t_area=5.0).get_params() == {
        **FragmentGrouper().get_params(), "t_chroma": 0.3, "t_area": 5.0}
    with pytest.raises(ParameterError, match="t_chroma"):
        grouper_for("robot-mbd", t_chroma=0.0)


def _random_descriptor(rng, bins: int = 8) -> Descriptor:
    chroma = rng.dirichlet(np.full(bins * bins, 0.3)).reshape(bins, bins).astype(np.float32)
    lhist = rng.dirichlet(np.full(bins, 0.5)).astype(np.float32)
    w, h = (int(v) for v in rng.integers(10, 60, 2))
    return Descriptor(float(rng.integers(50, 3000)), w, h, chroma, lhist)


def test_the_groupers_distances_are_the_four_measures_of_every_group():
    """Kept summaries and the classifiers taken in turn give what the four measures of
    each group's current summary give, image after image, and after a member is put
    back from outside (the memory's restore)."""
    rng = np.random.default_rng(5)
    g = FragmentGrouper(t_area=2.0, t_aspect=0.5, t_chroma=0.6, t_uniformity=0.2, bins=8)

    def reference(descs):
        t = g.thresholds
        out = np.full((len(descs), len(g)), np.inf)
        for j, grp in enumerate(g.groups_):
            for i, d in enumerate(descs):
                m = measures(d, grp.area, grp.log_aspect, grp.chroma, grp.uniformity)
                if (m < t).all():
                    norm = np.r_[np.log(m[0]) / np.log(t[0]), m[1:] / t[1:]]
                    out[i, j] = np.sqrt((norm**2).sum())
        return out

    for k in range(40):
        descs = [_random_descriptor(rng) for _ in range(int(rng.integers(1, 5)))]
        np.testing.assert_allclose(g._distances(descs), reference(descs), rtol=1e-12)
        assert np.array_equal(g._distances(descs), g.match(descs)[0])
        g.partial_fit(descs, k)
        if k == 20:
            g.restore_member(g.groups_[0].id, Member(_random_descriptor(rng), "restored"))
    assert sum(len(grp) > 1 for grp in g.groups_) >= 5  # fragments did join groups


def test_a_group_stays_closed_to_an_image_it_holds_across_calls_and_restores():
    d = _random_descriptor(np.random.default_rng(9))
    g = FragmentGrouper(bins=8)
    a = g.partial_fit([d], "a")[0]
    assert g.partial_fit([d], "a")[0] != a  # the same image again: a group of its own
    assert g.partial_fit([d], "b")[0] == a  # another image joins it
    g.restore_member(a, Member(d, "c"))
    assert g.partial_fit([d], "c")[0] != a
    assert g.predict([d]) == [a]  # predicting changes nothing and is not closed
