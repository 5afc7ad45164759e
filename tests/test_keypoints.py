"""Keypoint detector trained from a group's fragments: held-out views in clutter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from objects_support import HELD_OUT, LEARN, OBJ_IDS, background, scene, view

from curiosa.detectors.keypoints import KeypointDetector, ObjectModel, train_object
from curiosa.errors import ParameterError


def _trained(method="sift", objs=OBJ_IDS, coarse_train=False, **kw) -> KeypointDetector:
    det = KeypointDetector(method, budget_ms=None, **kw)
    for o in objs:
        pairs = [view(o, a) for a in LEARN]
        det.fit_object(o, [c for c, _ in pairs], [m for _, m in pairs], coarse=coarse_train)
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
    for a, b in zip(m.templates, m2.templates, strict=True):
        for field in ("points", "descriptors", "outline", "angles", "scales"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.size == b.size
    with pytest.raises(ParameterError):
        ObjectModel.from_bytes(b"not a model")
    # as sessions until 25 wrote them (numpy's savez_compressed): still read
    import io

    z = np.load(io.BytesIO(m.to_bytes()))
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: z[k] for k in z.files})
    m3 = ObjectModel.from_bytes(buf.getvalue())
    np.testing.assert_array_equal(m3.templates[-1].descriptors, m.templates[-1].descriptors)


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


def _rot_scale(deg: float, s: float, tx: float = 5.0, ty: float = -3.0) -> np.ndarray:
    c, si = s * np.cos(np.radians(deg)), s * np.sin(np.radians(deg))
    return np.array([[c, -si, tx], [si, c, ty], [0.0, 0.0, 1.0]])


def test_pose_check_keeps_matches_that_agree_with_the_transform():
    from curiosa.detectors.keypoints import _pose_consistent

    H = _rot_scale(30.0, 2.0)
    src = np.array([[10.0, 4.0], [200.0, 3.0], [350.0, 8.0], [0.0, 4.0], [np.nan, np.nan]],
                   np.float32)
    dst = np.array([[40.0, 8.5],    # turned by 30°, twice the size: agrees
                    [225.0, 5.5],   # 25° and 1.83x: within 30° and 1.6 x 2
                    [200.0, 16.0],  # turned by -150°: a chance match
                    [30.0, 2.0],    # right turn, a quarter of the predicted size
                    [123.0, 9.0]],  # no stored attributes: passes
                   np.float32)
    assert _pose_consistent(H, src, dst).tolist() == [True, True, False, False, True]


def test_pose_cluster_keeps_the_most_voted_pose_per_template():
    from curiosa.detectors.keypoints import _pose_cluster

    rng = np.random.default_rng(0)
    n_true, n_clutter = 7, 9
    # template 0: 7 matches turned by ~100° at ~1.5x and 9 scattered ones; template 1: 3
    src = np.column_stack([rng.uniform(0, 360, n_true + n_clutter + 3),
                           rng.uniform(2, 6, n_true + n_clutter + 3)]).astype(np.float32)
    dst = src.copy()
    dst[:n_true, 0] = (src[:n_true, 0] + 100 + rng.uniform(-4, 4, n_true)) % 360
    dst[:n_true, 1] = src[:n_true, 1] * 1.5 * rng.uniform(0.95, 1.05, n_true)
    k = np.arange(n_clutter)
    dst[n_true:n_true + n_clutter, 0] = (src[n_true:n_true + n_clutter, 0] + 40 * k) % 360
    dst[n_true:n_true + n_clutter, 1] = src[n_true:n_true + n_clutter, 1] * 2.0 ** (k % 5 - 2)
    tid = np.r_[np.zeros(n_true + n_clutter, np.int64), np.ones(3, np.int64)]
    keep = _pose_cluster(tid, src, dst, 2)
    assert keep[:n_true].all()
    assert keep[n_true:n_true + n_clutter].sum() <= 2  # clutter that lands in the cell
    assert keep[-3:].sum() >= 1  # every template keeps its best cell


def test_keypoint_attributes_are_kept_and_old_models_still_load():
    pairs = [view(16, a) for a in LEARN]
    m = train_object(7, [c for c, _ in pairs], [k for _, k in pairs])
    t = m.templates[0]
    assert t.angles is not None and t.scales is not None
    assert len(t.angles) == len(t.scales) == len(t)
    assert np.all((t.angles >= 0) & (t.angles < 360)) and np.all(t.scales > 0)
    m2 = ObjectModel.from_bytes(m.to_bytes())
    np.testing.assert_array_equal(m2.templates[0].angles, t.angles)
    # a model saved before the attributes were kept: no pose check, still detected
    for tt in m.templates:
        tt.angles = tt.scales = None
    old = ObjectModel.from_bytes(m.to_bytes())
    assert old.templates[0].angles is None
    det = KeypointDetector(budget_ms=None)
    det.add(old)
    assert any(d.label == 7 for d in det.detect(scene(16, 10, None, 0, seed=2).image))


def test_homography_geometry_option():
    det = _trained("sift", geometry="homography", min_matches=8, min_inliers=6)
    s = scene(16, 10, None, 0, seed=2)
    assert any(d.label == 16 for d in det.detect(s.image))
    with pytest.raises(ParameterError):
        KeypointDetector(geometry="affine")


def test_inlier_share_counts_the_matches_before_pose_clustering():
    pairs = [view(16, a) for a in LEARN]
    det = KeypointDetector(budget_ms=None)
    det.fit_object(7, [c for c, _ in pairs], [k for _, k in pairs])
    t = det.models[7].templates[0]
    H = _rot_scale(10.0, 1.2, 60.0, 40.0)
    n = 12
    src = np.hstack([t.points[:n], np.column_stack([t.angles[:n], t.scales[:n]])])
    dst_xy = src[:, :2] @ H[:2, :2].T + H[:2, 2]
    dst = np.hstack([dst_xy, np.column_stack([(t.angles[:n] + 10.0) % 360, t.scales[:n] * 1.2])])
    src, dst = src.astype(np.float32), dst.astype(np.float32)
    status, d = det._verify(7, 0, src, dst, (480, 640, 3), n, None)
    assert status == "tried" and d is not None and d.inliers == n
    # the same 12 agreeing matches among 100 the template drew: a chance pose
    assert det._verify(7, 0, src, dst, (480, 640, 3), 200, None)[1] is None


def test_coarse_octave_moves_descriptors_one_octave_up():
    from curiosa.detectors.keypoints import _coarse_octave

    def packed(octave, layer):
        return (octave & 255) | (layer << 8)

    assert _coarse_octave(packed(-1, 1)) == packed(0, 0)
    assert _coarse_octave(packed(-1, 2)) == packed(0, 0)
    assert _coarse_octave(packed(2, 2)) == packed(3, 0)


def test_coarse_descriptors_same_keypoints_other_descriptors_still_detect():
    from curiosa.detectors.keypoints import _detect_compute, _make_extractor

    crop, mask = view(16, 0)
    fine = train_object(16, [crop], [mask]).templates[0]
    coarse = train_object(16, [crop], [mask], coarse=True).templates[0]
    # the keypoints are SIFT's own; only where their descriptors are sampled changes
    np.testing.assert_allclose(np.sort(coarse.points, axis=0), np.sort(fine.points, axis=0))
    assert not np.allclose(coarse.descriptors, fine.descriptors)
    det = _trained("sift", coarse_train=True)
    assert all(m.coarse for m in det.models.values())
    hits = sum(_hit(det, scene(o, a, None, bg, seed=a + bg), o)
               for o in OBJ_IDS for a in HELD_OUT for bg in (0, 1))
    assert hits >= 10, hits  # of 12
    for bg in (0, 1):
        assert det.detect(background(bg)[0]) == []
    # frames are described as the models are: coarsely here, finely once a model is not
    img = scene(16, 10, None, 0, seed=2).image
    g = np.ascontiguousarray(img[..., 1])  # any grey image: both paths see the same one
    ext = _make_extractor("sift", det.frame_features)
    rows = lambda d: d[np.lexsort(d.T[::-1])]  # noqa: E731 - frames come strongest first
    _, want = _detect_compute(ext, g, None, True)
    np.testing.assert_array_equal(rows(det.frame_features_of(g)[1]), rows(want))
    det.add(train_object(1, [view(1, 0)[0]], [view(1, 0)[1]]))
    _, want = _detect_compute(ext, g, None, False)
    np.testing.assert_array_equal(rows(det.frame_features_of(g)[1]), rows(want))
    det.close()


def test_coarse_flag_survives_serialisation_and_old_models_are_fine():
    pairs = [view(16, a) for a in LEARN]
    m = train_object(7, [c for c, _ in pairs], [k for _, k in pairs], coarse=True)
    assert m.coarse and ObjectModel.from_bytes(m.to_bytes()).coarse
    m.coarse = False
    assert not ObjectModel.from_bytes(m.to_bytes()).coarse
    # ORB has no octave pyramid of that kind: the flag is ignored
    assert not train_object(7, [pairs[0][0]], [pairs[0][1]], method="orb", coarse=True).coarse


def test_index_candidates_group_matches_by_template(sift):
    s = scene(16, 10, 19, 0, seed=2)
    fpts, fdesc, fattr = sift._frame_features(s.image)
    cands = sift._index_candidates(np.hstack([fpts, fattr]), fdesc, None)
    assert cands
    counts = [c[0] for c in cands]
    assert counts == sorted(counts, reverse=True)
    for n, label, rank, src, dst, votes in cands:
        assert n == len(src) == len(dst) >= sift.min_matches and votes >= n
        t = sift.models[label].templates[rank]
        tp = np.hstack([t.points, np.column_stack([t.angles, t.scales])])
        # every match of a candidate holds a keypoint of that very template
        assert all(np.any(np.all(tp == row, axis=1)) for row in src)
        assert all(np.any(np.all(np.hstack([fpts, fattr]) == row, axis=1)) for row in dst)
    assert cands[0][1] == 16


@pytest.fixture(scope="module")
def lite():
    det = _trained("lite")
    yield det
    det.close()


def test_lite_finds_held_out_views_and_nothing_else(lite):
    hits = sum(_hit(lite, scene(o, a, None, bg, seed=a + bg), o)
               for o in OBJ_IDS for a in HELD_OUT for bg in (0, 1))
    assert hits >= 10, hits  # of 12
    wrong = sum(d.label != o for o in OBJ_IDS for a in HELD_OUT
                for d in lite.detect(scene(o, a, None, 0, seed=a).image))
    assert wrong == 0
    for bg in (0, 1):
        assert lite.detect(background(bg)[0]) == []
    m = lite.models[16]
    assert m.templates[0].descriptors.shape[1] == 64
    m2 = ObjectModel.from_bytes(m.to_bytes())
    assert m2.method == "lite"
    np.testing.assert_array_equal(m2.templates[0].descriptors, m.templates[0].descriptors)


def test_lite_keypoints_turn_and_scale_with_the_image():
    import cv2

    from curiosa.detectors.keypoints import LiteFeatures, _pose_consistent

    g = np.ascontiguousarray(scene(16, 0, 1, 0, seed=4).image[..., 1])
    H = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    H[:2] = cv2.getRotationMatrix2D((160.0, 120.0), -40.0, 1.25)  # +40° in image axes
    warped = cv2.warpAffine(g, H[:2], (320, 240))
    ext = LiteFeatures(800)
    k1, d1 = ext.detect_and_compute(g)
    k2, d2 = ext.detect_and_compute(warped)
    assert len(k1) > 200 and d1.shape[1] == 64
    assert np.all(k1[:-1, 2] >= 0) and np.all(k1[:, 3] > 0)
    m = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
    good = [a for a, b in m if a.distance < 0.8 * b.distance]
    src = k1[[a.queryIdx for a in good]]
    dst = k2[[a.trainIdx for a in good]]
    proj = src[:, :2] @ H[:2, :2].T + H[:2, 2]
    right = np.hypot(*(proj - dst[:, :2]).T) < 2.0
    assert right.sum() >= 60 and right.mean() > 0.8, (right.sum(), right.mean())
    # orientation and size follow the transform (what the pose check relies on)
    ok = _pose_consistent(H, src[right][:, 2:], dst[right][:, 2:], max_angle=15, max_scale=1.2)
    assert ok.mean() > 0.9


def test_lite_spreads_frame_keypoints_when_it_must_cut():
    from curiosa.detectors.keypoints import LiteFeatures

    g = background(0)[0][..., 1].astype(np.float32)
    img = g.copy()
    img[:, 160:] = 128 + (g[:, 160:] - 128) * 0.35  # the right half at a third of the contrast
    img = np.ascontiguousarray(np.clip(img, 0, 255).astype(np.uint8))
    every = LiteFeatures(5000).detect_and_compute(img)[0]
    assert len(every) > 300 and 0.15 < (every[:, 0] > 165).mean() < 0.4
    right = [(LiteFeatures(200, spread=s).detect_and_compute(img)[0][:, 0] > 165).mean()
             for s in (False, True)]
    # cut by contrast, the weak half loses its keypoints; spread, it keeps a fair share
    assert right[0] < 0.15 and right[1] > 0.3, right


def test_budget_stops_index_lookups_and_frame_descriptors_come_strongest_first(sift):
    from curiosa.detectors.keypoints import QUERY_CHUNK

    s = scene(16, 10, 19, 0, seed=2)
    ds = sift.detect(s.image, budget_ms=None)
    n = sift.last_stats.frame_keypoints
    assert n > QUERY_CHUNK and not sift.last_stats.out_of_time and ds
    assert sift.last_stats.queries_skipped == 0
    # late: only the first chunk (the strongest keypoints) is looked up
    sift.detect(s.image, budget_ms=0.001)
    st = sift.last_stats
    assert st.out_of_time and st.queries_skipped == n - QUERY_CHUNK
    sift.guarantee_first = False  # strict: no lookup at all
    try:
        assert sift.detect(s.image, budget_ms=0.001) == []
        assert sift.last_stats.queries_skipped == n
    finally:
        sift.guarantee_first = True
    ext = sift._extractor
    kps = ext.detect(np.ascontiguousarray(s.image[..., 1]), None)
    from curiosa.detectors.keypoints import _keypoints

    pts, _ = _keypoints(ext, np.ascontiguousarray(s.image[..., 1]), None, False)
    resp = {(round(k.pt[0], 3), round(k.pt[1], 3)): k.response for k in kps}
    r = [resp[(round(float(x), 3), round(float(y), 3))] for x, y in pts[:50, :2]]
    assert r == sorted(r, reverse=True)


# -- inverted-file index, numba kernels (issue 4: the frame budget) -----------------------


def _brute_knn(X, Q, k):
    d = ((Q[:, None, :].astype(np.float64) - X[None].astype(np.float64)) ** 2).sum(axis=2)
    idx = np.argsort(d, axis=1, kind="stable")[:, :k]
    return idx, np.take_along_axis(d, idx, axis=1)


def test_ivf_index_probing_every_list_is_an_exact_search():
    from curiosa.detectors.keypoints import _IVFIndex

    rng = np.random.default_rng(0)
    centres = rng.normal(0, 80, (100, 64))  # clustered, as descriptors of object views are
    X = (centres[rng.integers(0, 100, 3000)] + rng.normal(0, 25, (3000, 64))).astype(np.float32)
    Q = np.vstack([X[:40] + rng.normal(0, 3, (40, 64)),
                   centres[:40] + rng.normal(0, 25, (40, 64))]).astype(np.float32)
    ref_i, ref_d = _brute_knn(X, Q, 6)
    for dims in (None, -1):  # all dimensions / half of them in the int8 codes
        # every list probed, enough candidates re-ranked on the floats: exact
        ix = _IVFIndex(X, probes=10_000, code_dims=dims, extra=100)
        idx, dist = ix.knnSearch(Q, 6)
        assert idx.dtype == np.int32 and dist.dtype == np.float32 and idx.shape == (80, 6)
        np.testing.assert_array_equal(idx[:40, 0], np.arange(40))  # the perturbed originals
        np.testing.assert_array_equal(idx, ref_i)
        np.testing.assert_allclose(dist, ref_d, rtol=1e-4)  # squared L2, nearest first
    # deterministic: the same data give the same index and answers
    a = _IVFIndex(X, probes=4).knnSearch(Q, 6)
    b = _IVFIndex(X, probes=4).knnSearch(Q, 6)
    np.testing.assert_array_equal(a[0], b[0])


def test_ivf_index_with_few_descriptors_pads_like_flann():
    from curiosa.detectors.keypoints import _IVFIndex

    rng = np.random.default_rng(1)
    X = rng.normal(0, 1, (3, 8)).astype(np.float32)
    idx, dist = _IVFIndex(X, probes=1).knnSearch(X[:2], 5)
    assert idx.shape == (2, 5)
    np.testing.assert_array_equal(idx[:, 0], [0, 1])
    # a query sees only its probed list: missing neighbours are -1 at infinite distance
    assert np.all((idx >= 0) == np.isfinite(dist))
    assert np.all(np.diff(np.where(np.isfinite(dist), dist, 1e30), axis=1) >= 0)


def test_approximate_ivf_finds_most_true_nearest_neighbours():
    from curiosa.detectors.keypoints import _IVFIndex

    rng = np.random.default_rng(2)
    centres = rng.normal(0, 80, (200, 64))
    X = (centres[rng.integers(0, 200, 8000)] + rng.normal(0, 25, (8000, 64))).astype(np.float32)
    Q = (X[rng.choice(8000, 300, replace=False)] + rng.normal(0, 10, (300, 64))).astype(
        np.float32)
    ref_i, _ = _brute_knn(X, Q, 1)
    idx, _ = _IVFIndex(X).knnSearch(Q, 6)
    assert (idx[:, 0] == ref_i[:, 0]).mean() > 0.8


def test_index_option_defaults_and_validation(lite, sift):
    assert lite.index == "auto" and lite._index_kind() == "ivf"
    assert sift._index_kind() == "ivf"  # since session 25
    lite._build_index()
    sift._build_index()
    from curiosa.detectors.keypoints import _IVFIndex

    assert isinstance(lite._index, _IVFIndex) and isinstance(sift._index, _IVFIndex)
    flann = KeypointDetector("sift", index="flann")
    for m in sift.models.values():
        flann.add(m)
    flann._build_index()
    assert not isinstance(flann._index, _IVFIndex)
    orb = KeypointDetector("orb")
    assert orb._index_kind() == "ivf"
    assert KeypointDetector("orb", index="flann")._index_kind() == "flann"
    with pytest.raises(ParameterError):
        KeypointDetector("lite", index="hnsw")
    with pytest.raises(ParameterError):
        KeypointDetector("lite", probes=0)


def test_both_float_methods_still_detect_with_a_flann_index(lite, sift):
    s = scene(16, 10, 19, 0, seed=2)
    for base, index in ((lite, "flann"), (sift, "flann")):
        det = KeypointDetector(base.method, budget_ms=None, threads=1, index=index)
        for m in base.models.values():
            det.add(m)
        assert any(d.label == 16 for d in det.detect(s.image)), (base.method, index)
        det.close()


def _brute_hamming(X, Q, k):
    d = (np.unpackbits(Q, axis=1)[:, None, :] != np.unpackbits(X, axis=1)[None]).sum(axis=2)
    idx = np.argsort(d, axis=1, kind="stable")[:, :k]
    return idx, np.take_along_axis(d, idx, axis=1)


def _clustered_bits(rng, n, n_centres=60, flip=0.12):
    """ORB-like binary descriptors: noisy copies of a few centres (views of one texture
    share most bits)."""
    centres = rng.integers(0, 2, (n_centres, 256), dtype=np.uint8)
    bits = centres[rng.integers(0, n_centres, n)]
    bits ^= (rng.random(bits.shape) < flip).astype(np.uint8)
    return np.packbits(bits, axis=1)


def test_binary_ivf_probing_every_list_is_an_exact_hamming_search():
    from curiosa.detectors.keypoints import _BinaryIVFIndex

    rng = np.random.default_rng(3)
    X = _clustered_bits(rng, 3000)
    Q = np.vstack([X[:40], _clustered_bits(rng, 40)])
    ref_i, ref_d = _brute_hamming(X, Q, 6)
    ix = _BinaryIVFIndex(X, probes=10_000)
    idx, dist = ix.knnSearch(Q, 6)
    assert idx.dtype == np.int32 and dist.dtype == np.float32 and idx.shape == (80, 6)
    np.testing.assert_array_equal(dist, ref_d)  # Hamming distances, nearest first
    np.testing.assert_array_equal(idx[:40, 0], np.arange(40))  # the queries themselves
    # the returned neighbours are at those distances (ties may come in another order)
    got = (np.unpackbits(Q, axis=1)[:, None, :] != np.unpackbits(X[idx], axis=2)).sum(axis=2)
    np.testing.assert_array_equal(got, ref_d)
    assert len(set(idx.ravel().tolist())) > 40
    a = _BinaryIVFIndex(X, probes=4).knnSearch(Q, 6)  # deterministic
    b = _BinaryIVFIndex(X, probes=4).knnSearch(Q, 6)
    np.testing.assert_array_equal(a[0], b[0])
    # few descriptors: missing neighbours are -1 at infinite distance, as FLANN pads
    idx, dist = _BinaryIVFIndex(X[:3], probes=1).knnSearch(X[:2], 5)
    assert np.all((idx >= 0) == np.isfinite(dist)) and list(idx[:, 0]) == [0, 1]
    with pytest.raises(ParameterError, match="binary descriptors"):
        _BinaryIVFIndex(np.zeros((5, 30), np.uint8))


def test_binary_ivf_finds_the_true_nearest_orb_neighbours():
    """On real ORB descriptors of COIL views, the default four probes find nearly every
    exact nearest neighbour of the held-out views' descriptors."""
    from curiosa.detectors.keypoints import _BinaryIVFIndex

    def descriptors(angles):
        return np.vstack([t.descriptors for o in OBJ_IDS for t in train_object(
            o, *zip(*[view(o, a) for a in angles], strict=True), method="orb",
            max_templates=len(angles)).templates])

    X = descriptors((0, 20, 40, 60))
    Q = descriptors(HELD_OUT)
    assert len(X) > 1500 and len(Q) > 500
    _, ref_d = _brute_hamming(X, Q, 1)
    _, dist = _BinaryIVFIndex(X).knnSearch(Q, 6)
    found = dist[:, 0] == ref_d[:, 0]  # the nearest distance found (ties: any of them)
    assert found.mean() > 0.85
    # and nearly always for the close pairs, the ones a ratio test keeps
    close = ref_d[:, 0] < 40
    assert close.sum() > 300 and found[close].mean() > 0.9


def test_orb_with_lsh_and_with_the_binary_inverted_file_both_detect():
    base = _trained("orb", threads=1)
    s = scene(16, 10, None, 0, seed=1)
    for index in ("auto", "flann"):
        det = KeypointDetector("orb", budget_ms=None, threads=1, index=index)
        for m in base.models.values():
            det.add(m)
        assert [d.label for d in det.detect(s.image)] == [16], index
        assert det.detect(background(1)[0]) == []
        det.close()
    base.close()


def _pose_cluster_reference(tid, src_attr, dst_attr, n_templates):
    """The numpy implementation the numba one replaced (kept as the specification)."""
    from curiosa.detectors.keypoints import _N_ROT, _ROT_BIN

    n = len(tid)
    rot = (dst_attr[:, 0] - src_attr[:, 0]) % 360.0
    with np.errstate(divide="ignore", invalid="ignore"):
        lsc = np.log2(dst_attr[:, 1] / src_attr[:, 1])
    known = np.isfinite(rot) & np.isfinite(lsc)
    rot = np.where(known, rot, 0.0)
    lsc = np.clip(np.where(known, lsc, 0.0), -7.9, 7.9)
    best_count = np.zeros(n_templates, np.int64)
    best_grid = np.full(n_templates, -1, np.int64)
    best_cell = np.full(n_templates, -1, np.int64)
    keys = []
    for dr in (0.0, 0.5):
        rb = np.floor(rot / _ROT_BIN + dr).astype(np.int64) % _N_ROT
        for ds in (0.0, 0.5):
            sb = np.floor(lsc + 8.0 + ds).astype(np.int64)
            k = (tid * _N_ROT + rb) * 17 + sb
            cells, cnt = np.unique(k, return_counts=True)
            t_of = cells // (_N_ROT * 17)
            order = np.lexsort((-cnt, t_of))
            head = order[np.r_[True, t_of[order][1:] != t_of[order][:-1]]]
            better = head[cnt[head] > best_count[t_of[head]]]
            best_count[t_of[better]] = cnt[better]
            best_grid[t_of[better]] = len(keys)
            best_cell[t_of[better]] = cells[better]
            keys.append(k)
    keep = np.zeros(n, bool)
    for g, k in enumerate(keys):
        keep |= (best_grid[tid] == g) & (k == best_cell[tid])
    return keep | ~known


def test_pose_cluster_kernel_equals_the_numpy_reference():
    from curiosa.detectors.keypoints import _pose_cluster

    rng = np.random.default_rng(3)
    for trial in range(300):
        n, T = int(rng.integers(1, 200)), int(rng.integers(1, 30))
        tid = rng.integers(0, T, n).astype(np.int64)
        src = np.column_stack([rng.uniform(0, 360, n), rng.uniform(1, 10, n)]).astype(np.float32)
        dst = src.copy()
        dst[:, 0] = (src[:, 0] + rng.choice([0, 30, 95], n) + rng.normal(0, 8, n)) % 360
        dst[:, 1] = src[:, 1] * rng.choice([0.5, 1, 2], n) * np.exp(rng.normal(0, 0.2, n))
        if trial % 3 == 0:  # votes on cell borders and ties
            dst[:, 0] = np.round(dst[:, 0] / 15) * 15
            dst[:, 1] = src[:, 1] * 2.0 ** (np.round(np.log2(dst[:, 1] / src[:, 1]) * 2) / 2)
        if trial % 5 == 0:
            src[rng.random(n) < 0.1] = np.nan
        np.testing.assert_array_equal(_pose_cluster(tid, src, dst, T),
                                      _pose_cluster_reference(tid, src, dst, T))


def test_fast_atan2_bins_within_a_third_of_a_degree():
    from curiosa.detectors.keypoints import _atan2_bins

    rng = np.random.default_rng(4)
    for x, y in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 1.0), (-2.0, -1e-6)]:
        ref = math.degrees(math.atan2(y, x)) % 360.0
        got = _atan2_bins(np.float32(y), np.float32(x)) * 10.0
        assert 0.0 <= got <= 360.0
        assert abs((got - ref + 180.0) % 360.0 - 180.0) < 0.3, (x, y, got, ref)
    for x, y in rng.normal(0, 1, (200, 2)).astype(np.float32):
        ref = math.degrees(math.atan2(y, x)) % 360.0
        got = _atan2_bins(y, x) * 10.0
        assert abs((got - ref + 180.0) % 360.0 - 180.0) < 0.3


def test_lite_describes_keypoints_at_the_border_and_keeps_their_order():
    from curiosa.detectors.keypoints import LiteFeatures

    g = background(1)[0][..., 1]
    ext = LiteFeatures(3000)
    kps, desc = ext.detect_and_compute(np.ascontiguousarray(g))
    assert len(kps) == len(desc) > 100 and np.isfinite(desc).all()
    np.testing.assert_allclose(np.linalg.norm(desc, axis=1), 512.0, rtol=1e-3)
    h, w = g.shape
    near = (kps[:, 0] < 8) | (kps[:, 1] < 8) | (kps[:, 0] > w - 9) | (kps[:, 1] > h - 9)
    assert near.any()  # their sampling discs reach past the edge: the edge repeats
    # keypoints come strongest first (several orientations of one keypoint in a row)
    K, _ = ext._extrema(g.astype(np.float32) * np.float32(1.0 / 255.0))  # as it does
    by_contrast = K[np.argsort(-K[:, 3], kind="stable")]
    rank = {(float(x), float(y), float(z)): i for i, (x, y, z) in
            enumerate(by_contrast[:, :3].tolist())}
    r = [rank[(float(x), float(y), float(z))] for x, y, z in kps[:, [0, 1, 3]].tolist()]
    assert r == sorted(r) and len(set(r)) > 0.8 * len(r)


def _ratio_reference(idx, dist, idx_obj, idx_tmpl, idx_known, allowed, ratio, strict, sq):
    """The numpy ratio test the numba kernel replaced (kept as the specification)."""
    valid = idx >= 0
    idx = np.where(valid, idx, 0)
    dist = np.where(valid, dist.astype(np.float64), np.inf)
    if sq:
        dist = np.sqrt(np.maximum(dist, 0.0))
    obj = np.where(valid, idx_obj[idx], -1)
    diff = obj[:, :, None] != obj[:, None, :]
    d_other = np.where(diff, dist[:, None, :], np.inf).min(axis=2)
    kth = np.where(np.isfinite(dist), dist, -np.inf).max(axis=1, keepdims=True)
    no_other = np.isinf(d_other)
    d_other = np.where(no_other, kth, d_other)
    r = np.where(idx_known[idx] & ~no_other, ratio, strict)
    ok = valid & (dist < r * d_other) & allowed[idx]
    rows, cols = np.nonzero(ok)
    tid = idx_tmpl[idx[rows, cols]]
    _, first = np.unique(rows.astype(np.int64) * (idx_tmpl.max() + 1) + tid, return_index=True)
    return rows[first], cols[first], tid[first]


def test_ratio_matches_kernel_equals_the_numpy_reference():
    from curiosa.detectors.keypoints import _ratio_matches

    rng = np.random.default_rng(5)
    n_index = 400
    idx_obj = rng.integers(0, 6, n_index).astype(np.int64)
    idx_tmpl = (idx_obj * 3 + rng.integers(0, 3, n_index)).astype(np.int64)
    idx_known = rng.random(n_index) > 0.1
    for trial in range(60):
        nq, k = int(rng.integers(1, 80)), int(rng.integers(2, 7))
        idx = rng.integers(0, n_index, (nq, k)).astype(np.int32)
        idx[rng.random((nq, k)) < 0.05] = -1
        dist = np.sort(rng.uniform(0, 1e4, (nq, k)), axis=1).astype(np.float32)
        if trial % 4 == 0:  # one object's views only: no competitor among the k
            idx = np.where(idx >= 0, np.flatnonzero(idx_obj == 2)[idx % 10], -1).astype(np.int32)
        allowed = np.ones(n_index, bool) if trial % 2 else np.isin(idx_obj, [1, 2, 4])
        sq = trial % 3 != 0
        got = _ratio_matches(idx, dist, idx_obj, idx_tmpl, idx_known, allowed, 0.95, 0.85, sq)
        ref = _ratio_reference(idx, dist, idx_obj, idx_tmpl, idx_known, allowed, 0.95, 0.85,
                               sq)
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(g, r)


def _extrema_reference(G, first, last, thr0, contrast, edge):
    """DoG extrema as ``_lite_extrema`` found them before it was fused: candidates from
    OpenCV's |DoG| stack and its 3 x 3 dilation, then the same Newton step and tests in
    plain Python (float64, the kernel's arithmetic)."""
    import cv2

    A = np.abs(np.diff(G, axis=0))
    M = np.stack([cv2.dilate(a, np.ones((3, 3), np.uint8)) for a in A])
    h, w = G.shape[1:]
    e1 = (edge + 1.0) ** 2
    out = []
    for i in range(first, last + 1):
        m3 = np.maximum(np.maximum(M[i - 1], M[i]), M[i + 1])
        ok = (A[i] > thr0) & (A[i] >= m3)
        ok[:4], ok[h - 4:], ok[:, :4], ok[:, w - 4:] = False, False, False, False
        for y, x in zip(*np.nonzero(ok), strict=True):
            def d(j, yy, xx, i=i, y=y, x=x):  # DoG at layer i + j, offset (yy, xx)
                return float(G[i + j + 1, y + yy, x + xx] - G[i + j, y + yy, x + xx])

            d0c = d(0, 0, 0)
            dx, dy, ds = (d(0, 0, 1) - d(0, 0, -1)) * 0.5, (d(0, 1, 0) - d(0, -1, 0)) * 0.5, \
                (d(1, 0, 0) - d(-1, 0, 0)) * 0.5
            dxx = d(0, 0, 1) + d(0, 0, -1) - 2 * d0c
            dyy = d(0, 1, 0) + d(0, -1, 0) - 2 * d0c
            dss = d(1, 0, 0) + d(-1, 0, 0) - 2 * d0c
            dxy = (d(0, 1, 1) - d(0, 1, -1) - d(0, -1, 1) + d(0, -1, -1)) * 0.25
            dxs = (d(1, 0, 1) - d(1, 0, -1) - d(-1, 0, 1) + d(-1, 0, -1)) * 0.25
            dys = (d(1, 1, 0) - d(1, -1, 0) - d(-1, 1, 0) + d(-1, -1, 0)) * 0.25
            c00, c01, c02 = dyy * dss - dys * dys, dxs * dys - dxy * dss, dxy * dys - dxs * dyy
            c11, c12, c22 = dxx * dss - dxs * dxs, dxy * dxs - dxx * dys, dxx * dyy - dxy * dxy
            det3 = dxx * c00 + dxy * c01 + dxs * c02
            if not abs(det3) > 1e-12:
                continue
            inv = 1.0 / det3
            ox = -(c00 * dx + c01 * dy + c02 * ds) * inv
            oy = -(c01 * dx + c11 * dy + c12 * ds) * inv
            os_ = -(c02 * dx + c12 * dy + c22 * ds) * inv
            if not (abs(ox) < 1 and abs(oy) < 1 and abs(os_) < 1):
                continue
            contr = d0c + 0.5 * (dx * ox + dy * oy + ds * os_)
            tr, det2 = dxx + dyy, dxx * dyy - dxy * dxy
            if abs(contr) * 2 >= contrast and det2 > 0 and tr * tr * edge < e1 * det2:
                out.append((x + min(max(ox, -0.5), 0.5), y + min(max(oy, -0.5), 0.5),
                            min(max(os_, -0.5), 0.5), abs(contr), i))
    return np.array(out, np.float32).reshape(-1, 5)


def test_lite_extrema_kernel_equals_the_reference():
    from curiosa.detectors.keypoints import LiteFeatures, _lite_extrema

    g = scene(16, 40, 1, 0, seed=2).image[..., 1].astype(np.float32) * np.float32(1 / 255)
    ext = LiteFeatures()
    stacks = list(ext._stacks(g))
    assert len(stacks) >= 3
    found = []
    for _, _, gs, layers in stacks[:3]:  # full resolution (two octaves), then halves
        args = (gs, layers.start, layers.stop - 1, 0.25 * ext.contrast, ext.contrast, ext.edge)
        got = _lite_extrema(*args)
        ref = _extrema_reference(*args)
        np.testing.assert_array_equal(got, ref)
        found.append(len(ref))
    assert found[0] > 100 and min(found) > 0, found


def test_lite_orientation_hist_kernel_equals_the_reference():
    from curiosa.detectors.keypoints import _LITE_OW, _atan2_bins, _lite_orientation_hist

    g = scene(19, 20, 1, 1, seed=3).image[..., 1].astype(np.float32) * np.float32(1 / 255)
    rng = np.random.default_rng(6)
    n = _LITE_OW.shape[0] + 2
    ys, xs = rng.integers(0, g.shape[0] - n, 40), rng.integers(0, g.shape[1] - n, 40)
    smp = np.stack([g[y : y + n, x : x + n] for y, x in zip(ys, xs, strict=True)])
    ref = np.zeros((len(smp), 36), np.float64)
    for k, s in enumerate(smp):
        for r, c in zip(*np.nonzero(_LITE_OW), strict=True):
            gx = s[r + 1, c + 2] - s[r + 1, c]
            gy = s[r + 2, c + 1] - s[r, c + 1]
            mag = math.sqrt(float(gx) ** 2 + float(gy) ** 2) * float(_LITE_OW[r, c])
            bf = float(_atan2_bins(gy, gx))
            b0 = min(int(bf), 35)
            ref[k, b0] += mag * (1 - (bf - b0))
            ref[k, (b0 + 1) % 36] += mag * (bf - b0)
    got = _lite_orientation_hist(smp, _LITE_OW)
    assert (ref.sum(axis=1) > 0).all()
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-5 * ref.max())


def test_orientation_peaks_kernel_equals_the_numpy_reference():
    from curiosa.detectors.keypoints import (
        _LITE,
        _LITE_OW,
        _lite_orientation_hist,
        _orientation_peaks,
    )

    g = background(1)[0][..., 1].astype(np.float32) * np.float32(1 / 255)
    rng = np.random.default_rng(7)
    n = _LITE_OW.shape[0] + 2
    ys, xs = rng.integers(0, g.shape[0] - n, 300), rng.integers(0, g.shape[1] - n, 300)
    smp = np.stack([g[y : y + n, x : x + n] for y, x in zip(ys, xs, strict=True)])
    hs = _lite_orientation_hist(smp, _LITE_OW) @ _LITE[6]
    hs[0] = 1.0  # flat: no peak
    hs[1, 3] = hs[1, 3 + 18] = hs[1].max() + 1.0  # two equal peaks
    # the numpy version the kernel replaced
    left, right = np.roll(hs, 1, 1), np.roll(hs, -1, 1)
    peak = (hs > left) & (hs > right) & (hs >= 0.8 * hs.max(axis=1, keepdims=True))
    pk, pb = np.nonzero(peak)
    lv, cv, rv = left[pk, pb], hs[pk, pb], right[pk, pb]
    den = lv - 2 * cv + rv
    safe = np.abs(den) > 1e-12
    frac = np.where(safe, 0.5 * (lv - rv) / np.where(safe, den, 1.0), 0.0)
    theta = ((pb + frac) * (2 * np.pi / 36)).astype(np.float32)
    got = _orientation_peaks(hs)
    assert len(pk) > 300 and (got[0] == 1).sum() == 2 and not (got[0] == 0).any()
    for a, b in zip(got, (pk, pb, theta), strict=True):
        np.testing.assert_array_equal(a, b)


def test_spread_order_kernel_equals_the_lexsort_reference():
    from curiosa.detectors.keypoints import _spread_order

    rng = np.random.default_rng(8)
    for n in (0, 1, 5, 700):
        cell = rng.integers(0, 16, n)
        cell[: n // 3] = 5  # one crowded cell
        key = -np.round(rng.random(n), 2).astype(np.float32)  # many equal keys
        # the numpy version the kernel replaced
        order = np.lexsort((key, cell))
        cs = cell[order]
        first = np.r_[0, np.flatnonzero(np.diff(cs)) + 1] if n else np.zeros(0, np.int64)
        rank = np.arange(n) - np.repeat(first, np.diff(np.r_[first, n]))
        ref = order[np.lexsort((key[order], rank))]
        np.testing.assert_array_equal(_spread_order(cell, key, 16), ref)


def test_lite_descriptor_kernel_equals_the_four_cell_reference():
    """Skipping the zero-weight cells changes no bit of the descriptors."""
    import numba

    from curiosa.detectors.keypoints import (
        _LITE_AXIS_CELL,
        _LITE_AXIS_N,
        _LITE_AXIS_W,
        _LITE_GAUSS,
        _LITE_SAMPLES,
        _lite_descriptors,
    )

    @numba.njit(fastmath=True)
    def four_cells(smp, cell, cell_w, gauss):  # the kernel before: every sample, 4 cells
        n, ng, _ = smp.shape
        out = np.zeros((n, 64), np.float32)
        acc = np.zeros((4, 16), np.float32)
        for k in range(n):
            acc[:] = 0.0
            for r in range(ng - 2):
                r0, r1 = cell[r, 0] * 4, cell[r, 1] * 4
                w0, w1 = cell_w[r, 0], cell_w[r, 1]
                for c in range(ng - 2):
                    g = gauss[r, c]
                    du = (smp[k, r + 1, c + 2] - smp[k, r + 1, c]) * g
                    dv = (smp[k, r + 2, c + 1] - smp[k, r, c + 1]) * g
                    c0, c1 = cell[c, 0], cell[c, 1]
                    for q, wt in ((r0 + c0, w0 * cell_w[c, 0]), (r0 + c1, w0 * cell_w[c, 1]),
                                  (r1 + c0, w1 * cell_w[c, 0]), (r1 + c1, w1 * cell_w[c, 1])):
                        acc[0, q] += wt * du
                        acc[1, q] += wt * dv
                        acc[2, q] += wt * abs(du)
                        acc[3, q] += wt * abs(dv)
            for j in range(4):
                for q in range(16):
                    out[k, j * 16 + q] = acc[j, q]
        return out

    g = background(1)[0][..., 1].astype(np.float32) * np.float32(1 / 255)
    rng = np.random.default_rng(9)
    n = _LITE_SAMPLES + 2
    ys, xs = rng.integers(0, g.shape[0] - n, 200), rng.integers(0, g.shape[1] - n, 200)
    smp = np.stack([g[y : y + n, x : x + n] for y, x in zip(ys, xs, strict=True)])
    got = _lite_descriptors(smp, _LITE_AXIS_CELL, _LITE_AXIS_W, _LITE_AXIS_N, _LITE_GAUSS)
    ref = four_cells(smp, _LITE_AXIS_CELL, _LITE_AXIS_W, _LITE_GAUSS)
    assert np.abs(ref).sum() > 0
    np.testing.assert_array_equal(got, ref)


def test_ivf_index_exact_with_code_dims_not_a_multiple_of_four():
    from curiosa.detectors.keypoints import _IVFIndex

    rng = np.random.default_rng(10)
    X = rng.normal(0, 50, (800, 24)).astype(np.float32)
    Q = (X[:30] + rng.normal(0, 2, (30, 24))).astype(np.float32)
    ref_i, _ = _brute_knn(X, Q, 5)
    for dims in (7, 13):  # the scan's four-dimension passes and the remainder
        idx, _ = _IVFIndex(X, probes=10_000, code_dims=dims, extra=800).knnSearch(Q, 5)
        np.testing.assert_array_equal(idx, ref_i)


def test_inside_polygon_even_odd():
    from curiosa.detectors.keypoints import points_in_polygon

    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], np.float32)
    pts = np.array([[5, 5], [15, 5], [-1, 5], [5, 11], [9.5, 0.5]], np.float32)
    assert points_in_polygon(pts, square).tolist() == [True, False, False, False, True]
    tilted = np.array([[5, 0], [10, 5], [5, 10], [0, 5]], np.float32)  # a diamond
    assert points_in_polygon(np.array([[5, 5], [1, 1], [9, 9]], np.float32),
                             tilted).tolist() == [
        True,
        False,
        False,
    ]


def test_a_weaker_detection_on_a_stronger_ones_object_is_dropped(sift):
    """Two groups of one object found at once, the weaker template projecting its outline
    above the object (as in the simulator, where a group's fragments took in the wall
    behind): ``exclusive`` drops it, since its keypoints lie on the stronger detection's
    object. Real detections of two different objects are both kept."""
    from dataclasses import replace

    from curiosa.detectors.keypoints import exclusive_detections

    s = scene(16, 30, 1, 0, seed=5)
    found = {d.label: d for d in sift.detect(s.image)}
    assert {16, 1} <= set(found)
    mug = found[16]
    assert mug.points.shape == (mug.inliers, 2)
    h = mug.bbox[3]
    dup = replace(
        mug,
        label=99,
        inliers=mug.inliers - 5,
        outline=mug.outline - np.array([0, h / 2], np.float32),
    )
    assert [d.label for d in exclusive_detections([mug, dup], 0.5)] == [16]
    assert [d.label for d in exclusive_detections([mug, found[1]], 0.5)] == [16, 1]
    # the detector applies it: the same scene gives the same two objects
    assert sift.exclusive == 0.5  # the default
    every = KeypointDetector("sift", budget_ms=None, exclusive=None)
    for m in sift.models.values():
        every.add(m)
    assert sorted(d.label for d in every.detect(s.image)) == sorted(found)
    with pytest.raises(ParameterError, match="exclusive"):
        KeypointDetector(exclusive=0.0)
    with pytest.raises(ParameterError, match="exclusive"):
        KeypointDetector(exclusive=1.5)


def test_a_keypoint_detection_holds_its_place_against_the_cascades(sift):
    """The learning loop's union of both detectors: a cascade window centred inside
    another group's keypoint detection is dropped; the same group's, or one elsewhere,
    is kept."""
    from curiosa.learning import CascadeDetection, keypoints_hold_places

    s = scene(16, 30, 1, 0, seed=5)
    found = {d.label: d for d in sift.detect(s.image)}
    mug, other = found[16], found[1]
    x, y, w, h = mug.bbox
    on_mug = CascadeDetection(7, (x + w // 4, y + h // 4, w // 2, h // 2), 30)
    same = CascadeDetection(16, on_mug.bbox, 30)
    ox, oy, ow, oh = other.bbox
    elsewhere = CascadeDetection(7, (ox, oy, ow, oh), 30)  # another object's place
    kept = keypoints_hold_places([on_mug, same, elsewhere], [mug])
    assert kept == [same, elsewhere]
    assert keypoints_hold_places([on_mug], []) == [on_mug]
    assert keypoints_hold_places([elsewhere], [mug, other]) == []


@pytest.mark.parametrize("strategy", ["index", "templates"])
def test_exclude_searches_as_if_an_object_had_never_been_learned(strategy):
    # one object's views in two models: in the index a learned view is claimed by its own
    # model (its exact descriptors win every nearest-neighbour and ratio test); excluding
    # that model shows which other model the view looks like: the same object's others
    det = KeypointDetector("sift", budget_ms=None, exclusive=None, strategy=strategy)
    for label, angles in ((0, (0, 10, 20)), (1, (30, 40)), (2, ())):
        pairs = [view(16, a) for a in angles] or [view(19, a) for a in LEARN]
        det.fit_object(label, [c for c, _ in pairs], [m for _, m in pairs])
    crop = view(16, 20)[0]
    if strategy == "index":
        assert [d.label for d in det.detect(crop)] == [0]
        assert [d.label for d in det.detect(crop, labels=[1, 2])] == []  # 0 competes
    else:  # each template is matched on its own: nothing competes
        assert sorted(d.label for d in det.detect(crop)) == [0, 1]
    assert [d.label for d in det.detect(crop, exclude=[0])] == [1]
    assert det.detect(crop, exclude=[0, 1]) == []  # the truck is not the mug
    det.close()


def test_a_detector_rebuilt_from_the_same_templates_finds_the_same():
    # FLANN's randomised kd-trees draw from OpenCV's RNG: the index is built seeded, so
    # whatever drew from that RNG before, the same templates give the same detections
    import cv2

    frames = [scene(o, a, d, bg, seed=10 * a + bg).image for o in OBJ_IDS
              for a in (10, 30, 60) for d in (None, 16 if o != 16 else 1) for bg in (0, 1)]
    found = []
    for other_draws in (1, 12345):
        det = _trained("sift", index="flann")
        cv2.setRNGSeed(other_draws)
        cv2.randu(np.zeros(100, np.float32), 0, 1)
        found.append([sorted((d.label, d.inliers, d.bbox) for d in det.detect(f))
                      for f in frames])
        det.close()
    assert found[0] == found[1]
    assert sum(len(f) for f in found[0]) >= len(frames) // 2


@pytest.mark.parametrize("method", ["lite", "orb"])
def test_ivf_lists_are_kept_while_objects_are_added_and_retrained_when_they_grow(method):
    from curiosa.detectors.keypoints import IVF_RETRAIN_GROWTH, _BinaryIVFIndex, _IVFIndex

    ivf = _BinaryIVFIndex if method == "orb" else _IVFIndex
    det = KeypointDetector(method, budget_ms=None, index="ivf")
    s = scene(OBJ_IDS[0], HELD_OUT[0], None, 0, seed=1)
    trained_on = []
    for k, o in enumerate(OBJ_IDS * 2):  # each object twice: the second time it is replaced
        pairs = [view(o, a) for a in (LEARN if k < len(OBJ_IDS) else LEARN[::2])]
        det.fit_object(o, [c for c, _ in pairs], [m for _, m in pairs])
        det.detect(s.image)  # builds the index
        data = np.vstack([det.models[lab].templates[r].descriptors for lab, r in det._tlist])
        n, ix = len(data), det._index
        assert det._idx_data is None  # (the index and the templates hold the descriptors)
        trained_on.append((n, ix.n_trained_))
        assert ix.n_trained_ / IVF_RETRAIN_GROWTH <= n <= IVF_RETRAIN_GROWTH * ix.n_trained_
        # the kept lists are those the same lists give every descriptor afresh
        again = ivf(data, probes=det.probes, like=ix)
        assert np.array_equal(again.assign_, ix.assign_)
        q = data[::7]
        for a, b in zip(again.knnSearch(q, 4), ix.knnSearch(q, 4), strict=True):
            assert np.array_equal(a, b)
    # each build kept the lists, or trained them on what it had when it could not
    kept = retrained = 0
    for (n, t), (_, before) in zip(trained_on[1:], trained_on, strict=False):
        assert t in (before, n)
        kept += t == before
        retrained += t == n != before
    assert trained_on[0][0] == trained_on[0][1] and kept >= 3 and retrained >= 1
    if method == "lite":  # (ORB finds few of these plain views at all)
        assert _hit(det, s, OBJ_IDS[0])
    det.close()
