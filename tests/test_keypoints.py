"""Keypoint detector trained from a group's fragments: held-out views in clutter."""

from __future__ import annotations

import numpy as np
import pytest
from objects_support import HELD_OUT, LEARN, OBJ_IDS, background, scene, view

from curiosa.detectors.keypoints import KeypointDetector, ObjectModel, train_object
from curiosa.errors import ParameterError


def _trained(method="sift", objs=OBJ_IDS, **kw) -> KeypointDetector:
    det = KeypointDetector(method, budget_ms=None, **kw)
    for o in objs:
        pairs = [view(o, a) for a in LEARN]
        det.fit_object(o, [c for c, _ in pairs], [m for _, m in pairs])
    return det


@pytest.fixture(scope="module")
def sift():
    det = _trained("sift")
    yield det
    det.close()


def _hit(det, s, label) -> bool:
    x, y, w, h = s.objects[0].bbox
    return any(d.label == label and x <= d.center[0] <= x + w and y <= d.center[1] <= y + h
               for d in det.detect(s.image))


def test_finds_held_out_views_in_clutter(sift):
    hits = {o: 0 for o in OBJ_IDS}
    wrong = 0
    for o in OBJ_IDS:
        for a in HELD_OUT:
            for bg in (0, 1):
                s = scene(o, a, None, bg, seed=a + bg)
                ds = sift.detect(s.image)
                wrong += sum(d.label != o for d in ds)
                hits[o] += _hit(sift, s, o)
    assert all(v >= 3 for v in hits.values()), hits  # of 4 scenes per object
    assert wrong == 0


def test_nothing_on_backgrounds_or_unknown_objects():
    det = _trained("sift", objs=(1, 16))
    for bg in (0, 1):
        assert det.detect(background(bg)[0]) == []
        # the truck was never learned: it is not reported as a box or a mug
        assert det.detect(scene(19, 10, None, bg, seed=3).image) == []


def test_detection_outline_and_bbox(sift):
    s = scene(16, 30, 1, 0, seed=5)
    ds = [d for d in sift.detect(s.image) if d.label == 16]
    assert ds
    d = ds[0]
    assert d.homography.shape == (3, 3)
    assert d.outline.ndim == 2 and d.outline.shape[1] == 2 and len(d.outline) >= 3
    tx, ty, tw, th = s.objects[0].bbox
    x, y, w, h = d.bbox
    ix = max(0, min(x + w, tx + tw) - max(x, tx)) * max(0, min(y + h, ty + th) - max(y, ty))
    assert ix / (w * h + tw * th - ix) > 0.4
    assert d.inliers >= sift.min_inliers


def test_templates_sorted_and_serialisation_round_trip():
    pairs = [view(16, a) for a in LEARN]
    m = train_object(7, [c for c, _ in pairs], [k for _, k in pairs])
    n = [len(t) for t in m.templates]
    assert n == sorted(n, reverse=True) and n[0] > 20
    m2 = ObjectModel.from_bytes(m.to_bytes())
    assert m2.label == 7 and m2.method == "sift" and len(m2.templates) == len(m.templates)
    np.testing.assert_array_equal(m2.templates[0].descriptors, m.templates[0].descriptors)
    with pytest.raises(ParameterError):
        ObjectModel.from_bytes(b"not a model")


def test_time_budget_and_thesis_strategy():
    det = _trained("sift", strategy="templates", threads=2)
    s = scene(16, 10, None, 1, seed=2)
    assert any(d.label == 16 for d in det.detect(s.image, budget_ms=None))
    assert det.last_stats.tried >= 1
    n_templates = sum(len(m.templates) for m in det.models.values())
    det.detect(s.image, budget_ms=0.001)  # no time: only each object's best template
    st = det.last_stats
    assert st.out_of_time and st.tried == len(OBJ_IDS)
    assert st.tried + st.skipped == n_templates
    det.guarantee_first = False  # strict budget: nothing at all
    assert det.detect(s.image, budget_ms=0.001) == []
    st = det.last_stats
    assert st.out_of_time and st.tried == 0 and st.skipped == n_templates
    det.close()


def test_orb_fast_option_and_single_thread():
    det = _trained("orb", threads=1)
    s = scene(16, 10, None, 0, seed=1)
    ds = det.detect(s.image)
    assert [d.label for d in ds] == [16]
    assert det.detect(background(1)[0]) == []
    with pytest.raises(ParameterError):
        det.add(train_object(1, [view(1, 0)[0]], method="sift"))


def test_bad_parameters():
    with pytest.raises(ParameterError):
        KeypointDetector("surf")
    with pytest.raises(ParameterError):
        KeypointDetector(ratio=1.5)
    with pytest.raises(ParameterError):
        KeypointDetector(min_matches=3, min_inliers=3)
    with pytest.raises(ParameterError):
        KeypointDetector().detect(np.zeros((10, 10, 4), np.uint8))
