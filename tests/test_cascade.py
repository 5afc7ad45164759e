"""Tests of the Viola-Jones cascade trainer and its OpenCV export (curiosa.detectors.cascade).

A small cascade (16 x 16 window, a few hundred positives) is trained once per session on
four COIL-100 views of one object (tests/fixtures/cascade) with negatives from the left
part of two background crops; two other views and the right part of the crops are held
out.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest

from curiosa.detectors import _haar
from curiosa.detectors.cascade import (
    CascadeTrainer,
    augment_positives,
    boost_stumps,
    coil_view,
    composite,
    integral_image,
    iou,
    object_window,
    train_cascade,
    truncate_cascade,
    windows_scanned,
)
from curiosa.errors import ParameterError

FIX = Path(__file__).parent / "fixtures" / "cascade"
TRAIN_VIEWS = (0, 20, 40, 50)
TEST_VIEWS = (10, 30)


def _rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


@pytest.fixture(scope="module")
def backgrounds() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(training parts, held-out parts) of the two background crops."""
    train, held = [], []
    for k in (0, 1):
        im = _rgb(FIX / f"background{k}.jpg")
        cut = int(im.shape[1] * 0.6)
        train.append(im[:, :cut])
        held.append(im[:, cut:])
    return train, held


@pytest.fixture(scope="module")
def trained(backgrounds) -> CascadeTrainer:
    views = [coil_view(FIX / f"obj26__{a}.png") for a in TRAIN_VIEWS]
    return train_cascade(
        [v for v, _ in views],
        [m for _, m in views],
        backgrounds[0],
        window=(16, 16),
        n_stages=8,
        n_positives=500,
        max_features=6000,
        random_state=0,
        progress=False,
    )


# --------------------------------------------------------------------------- building blocks


def test_integral_image_equals_cumsum():
    img = np.random.default_rng(0).integers(0, 256, (23, 31), dtype=np.uint8)
    ii, sq = integral_image(img)
    assert ii.shape == (24, 32) and ii.dtype == np.int32
    ref = np.zeros((24, 32), np.int64)
    ref[1:, 1:] = img.astype(np.int64).cumsum(0).cumsum(1)
    np.testing.assert_array_equal(ii, ref)
    ref2 = np.zeros((24, 32), np.int64)
    ref2[1:, 1:] = (img.astype(np.int64) ** 2).cumsum(0).cumsum(1)
    np.testing.assert_array_equal(sq, ref2)
    s, q = cv2.integral2(img, sdepth=cv2.CV_32S, sqdepth=cv2.CV_64F)
    np.testing.assert_array_equal(ii, s)
    np.testing.assert_array_equal(sq, q)


def test_basic_haar_features_match_opencv_set():
    rects, weights = _haar.generate_features(24, 24, "BASIC")
    assert len(rects) == 162336  # the count for OpenCV's BASIC mode at 24 x 24
    # every feature is one -1 rectangle covering it and inner +2 / +3 rectangles whose
    # weighted areas cancel it: a flat window gives 0
    area = rects[:, :, 2] * rects[:, :, 3]
    np.testing.assert_array_equal((area * weights).sum(1), 0)
    assert set(np.unique(weights[:, 0])) == {-1.0}
    assert set(np.unique(weights[:, 1])) == {2.0, 3.0}
    assert (rects[:, :, 0] + rects[:, :, 2] <= 24).all()
    assert (rects[:, :, 1] + rects[:, :, 3] <= 24).all()


def test_feature_values_are_normalised_like_opencv():
    rng = np.random.default_rng(1)
    p = rng.integers(0, 256, (5, 16, 16), dtype=np.uint8)
    ii, sq = _haar.integral_batch(p)
    vnf, ok = _haar.norm_factors(ii, sq)
    inner = p[:, 1:-1, 1:-1].reshape(5, -1).astype(np.float64)
    nf = np.sqrt(inner.size / 5 * (inner**2).sum(1) - inner.sum(1) ** 2)
    np.testing.assert_allclose(vnf, 1 / nf, rtol=1e-6)
    assert ok.all()
    rects, weights = _haar.generate_features(16, 16)
    vals = _haar.feature_values(ii, vnf, rects, weights, np.array([0, 100, 5000]))
    for j, f in enumerate([0, 100, 5000]):
        for i in range(5):
            raw = sum(
                weights[f, r] * p[i, y : y + h, x : x + w].astype(np.int64).sum()
                for r, (x, y, w, h) in enumerate(rects[f])
                if weights[f, r] != 0
            )
            assert vals[j, i] == pytest.approx(raw * vnf[i], rel=1e-5, abs=1e-6)
    # a flat window is rejected, as OpenCV's setWindow does (std <= 10)
    flat = np.full((1, 16, 16), 120, np.uint8)
    flat[0, ::2, ::2] = 128
    assert not _haar.norm_factors(*_haar.integral_batch(flat))[1][0]


def test_boosted_stumps_reduce_training_error():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (2, 400)).astype(np.float32)
    y = np.where(x[0] + 0.6 * x[1] > 0.1, 1, -1)  # separable, but not by one stump
    feats = np.vstack([x, rng.normal(size=(3, 400)).astype(np.float32)])
    stumps, errors = boost_stumps(feats, y, 60)
    assert len(stumps) == 60
    assert errors[0] > 0.08
    assert errors[-1] < errors[0] / 3
    assert errors[-1] < 0.03
    assert {s.feature for s in stumps} <= {0, 1} | {s.feature for s in stumps[10:]}
    assert sum(s.feature in (0, 1) for s in stumps) > 40  # noise features rarely chosen


def test_augment_positives_shapes_and_variety(backgrounds):
    img, m = coil_view(FIX / "obj26__0.png")
    pos = augment_positives([img], [m], backgrounds[0], 50, (20, 16))
    assert pos.shape == (50, 16, 20) and pos.dtype == np.uint8
    assert len({p.tobytes() for p in pos}) == 50
    assert pos.std() > 20


def test_parameter_errors(backgrounds):
    img, m = coil_view(FIX / "obj26__0.png")
    with pytest.raises(ParameterError):
        CascadeTrainer(min_hit_rate=1.5).fit([img], [m], backgrounds[0])
    with pytest.raises(ParameterError):
        CascadeTrainer(window=(4, 4)).fit([img], [m], backgrounds[0])
    with pytest.raises(ParameterError):
        CascadeTrainer().fit([img], [m, m], backgrounds[0])
    with pytest.raises(ParameterError):
        CascadeTrainer().fit([img], [np.zeros_like(m)], backgrounds[0])
    with pytest.raises(ParameterError):
        CascadeTrainer().predict(np.zeros((1, 24, 24), np.uint8))


def test_fit_accepts_fragments_and_blacks_out_their_sources(backgrounds):
    from dataclasses import dataclass

    @dataclass
    class Frag:  # the two attributes of curiosa.Fragment the trainer uses
        image: np.ndarray
        mask: np.ndarray

    obj, m = coil_view(FIX / "obj26__0.png")
    frags = []
    for k, bg in enumerate(backgrounds[0]):
        big = cv2.resize(bg, (200, 200))
        img, (x0, y0, x1, y1) = composite(obj, m, big, 20 + 30 * k, 40, 70)
        mask = np.zeros(img.shape[:2], bool)
        mask[y0:y1, x0:x1] = True
        frags.append(Frag(img, mask))
    tr = CascadeTrainer(
        window=(12, 12), n_stages=1, n_positives=60, max_features=500, progress=False
    ).fit(frags, negative_images=backgrounds[0][:1])
    assert tr.n_negative_images_ == 3  # two blacked-out sources + one background
    assert len(tr.stages_) == 1 and tr.positives_.shape == (60, 12, 12)


# --------------------------------------------------------------------------- trained cascade


def test_training_report(trained):
    assert 3 <= len(trained.stages_) <= 8
    assert trained.training_time_ > 0
    assert len(trained.report_) == len(trained.stages_)
    for r in trained.report_:
        assert r["hit_rate"] >= 0.995 - 1e-9
        assert r["false_alarm"] <= 0.5 or r["n_weak"] == trained.max_weak_per_stage
        assert r["n_weak"] == len(trained.stages_[r["stage"]][0])
    # negatives are bootstrapped: fewer and fewer background windows reach later stages
    acc = [r["neg_acceptance"] for r in trained.report_]
    assert acc[-1] < acc[0] / 10
    # the training positives still pass almost all
    assert trained.predict(trained.positives_).mean() > 0.9


def test_xml_loads_and_is_well_formed(trained, tmp_path):
    path = trained.to_xml(tmp_path / "c.xml")
    assert trained.xml_size_ == path.stat().st_size > 0
    det = cv2.CascadeClassifier(str(path))
    assert not det.empty()
    assert det.getOriginalWindowSize() == (16, 16)
    root = ET.parse(path).getroot().find("cascade")
    assert root.findtext("stageType") == "BOOST" and root.findtext("featureType") == "HAAR"
    assert int(root.findtext("stageNum")) == len(trained.stages_)
    stages = root.find("stages").findall("_")
    assert [int(s.findtext("maxWeakCount")) for s in stages] == [
        len(st) for st, _ in trained.stages_
    ]
    nodes = stages[0].find("weakClassifiers").find("_").findtext("internalNodes").split()
    assert nodes[:2] == ["0", "-1"]
    assert len(root.find("features").findall("_")) == len(trained.features_)
    # an OpenCV FileStorage read gives back the same numbers
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    s0 = fs.getNode("cascade").getNode("stages").at(0)
    assert np.float32(s0.getNode("stageThreshold").real()) == np.float32(trained.stages_[0][1])
    fs.release()


def _composites(trained, backgrounds, sizes=(40, 56)):
    out = []
    rng = np.random.default_rng(3)
    for a in TEST_VIEWS:
        img, m = coil_view(FIX / f"obj26__{a}.png")
        for bg in backgrounds[1]:
            big = cv2.resize(bg, None, fx=1.6, fy=1.6)
            for s in sizes:
                x = int(rng.integers(0, big.shape[1] - s))
                y = int(rng.integers(0, big.shape[0] - s))
                comp, box = composite(img, m, big, x, y, s)
                out.append((comp, object_window(box, trained.window, trained.margin)))
    return out


def test_opencv_and_python_agree_window_for_window(trained, backgrounds):
    det = trained.detector()
    images = [c for c, _ in _composites(trained, backgrounds)] + backgrounds[1]
    images += [cv2.resize(b, None, fx=2, fy=2) for b in backgrounds[0]]
    # a mosaic of positive windows (some tiles shifted by a pixel) gives many detections
    tiles = trained.positives_[:120].reshape(10, 12, 16, 16).transpose(0, 2, 1, 3)
    mosaic = np.ascontiguousarray(tiles.reshape(160, 192))
    images += [np.dstack([mosaic] * 3), np.dstack([np.roll(mosaic, (1, 3), (0, 1))] * 3)]
    n_windows = 0
    for img in images:
        g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        r = det.detectMultiScale(
            g, scaleFactor=1.5, minNeighbors=0, minSize=(16, 16), maxSize=(16, 16)
        )
        ocv = {(int(x), int(y)) for x, y, _, _ in np.asarray(r).reshape(-1, 4)}
        ours = {tuple(p) for p in trained.scan(g).tolist()}
        assert ours == ocv
        n_windows += len(ocv)
        # predict() on the cut-out windows agrees too
        pts = trained.predict_grid(g, step=2)
        wins = np.stack([g[y : y + 16, x : x + 16] for x, y in pts]) if len(pts) else None
        if wins is not None:
            assert trained.predict(wins).all()
        assert ocv <= {tuple(p) for p in pts.tolist()}
    assert n_windows > 50  # the comparison is not vacuous


def test_predict_matches_opencv_on_single_windows(trained):
    """Each window alone, padded so OpenCV evaluates exactly one position at (0, 0)."""
    rng = np.random.default_rng(5)
    wins = np.concatenate([trained.positives_[:150], rng.integers(0, 256, (50, 16, 16))])
    wins = wins.astype(np.uint8)
    det = trained.detector()
    ours = trained.predict(wins)
    theirs = []
    for w in wins:
        pad = np.zeros((18, 18), np.uint8)  # the image must exceed the window
        pad[:16, :16] = w
        r = det.detectMultiScale(pad, 1.5, 0, minSize=(16, 16), maxSize=(16, 16))
        theirs.append(any(x == 0 and y == 0 for x, y, _, _ in np.asarray(r).reshape(-1, 4)))
    np.testing.assert_array_equal(ours, np.array(theirs))
    assert 0 < ours.sum() < len(ours)


def test_a_truncated_cascade_accepts_what_passes_its_first_stages(trained, backgrounds):
    """OpenCV running the first k stages of the XML accepts exactly the windows that
    pass at least k stages, and the shorter cascade finds more."""
    from curiosa.learning import load_cascade

    xml = trained.to_xml_string()
    n = len(trained.stages_)
    rng = np.random.default_rng(7)
    grey = [cv2.cvtColor(c, cv2.COLOR_RGB2GRAY) for c in backgrounds[1]]
    wins = np.concatenate([trained.positives_[:100], rng.integers(0, 256, (100, 16, 16)),
                           [g[y:y + 16, x:x + 16] for g in grey
                            for y in range(0, g.shape[0] - 16, 12)
                            for x in range(0, g.shape[1] - 16, 12)]])
    wins = wins.astype(np.uint8)
    passed = trained.stages_passed(wins)
    accepted = {}
    for k in (2, n // 2, n):
        det = load_cascade(truncate_cascade(xml, k))
        got = []
        for w in wins:
            pad = np.zeros((18, 18), np.uint8)
            pad[:16, :16] = w
            r = det.detectMultiScale(pad, 1.5, 0, minSize=(16, 16), maxSize=(16, 16))
            got.append(any(x == 0 and y == 0 for x, y, _, _ in np.asarray(r).reshape(-1, 4)))
        accepted[k] = np.array(got)
        np.testing.assert_array_equal(accepted[k], passed >= k)
    assert accepted[2].sum() > accepted[n].sum() > 0
    for more in (n, n + 1):  # nothing to cut
        assert truncate_cascade(xml, more).count("<_>") == xml.count("<_>")
    # one <maxWeakCount> in the training parameters, one per stage kept
    assert truncate_cascade(xml, 2).count("<maxWeakCount>") == 3
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ParameterError, match="integer >= 1"):
            truncate_cascade(xml, bad)
    with pytest.raises(ParameterError, match="not a cascade XML"):
        truncate_cascade("<opencv_storage><x/></opencv_storage>", 1)
    with pytest.raises(ParameterError, match="not a cascade XML"):
        truncate_cascade("<<<", 1)


def test_detects_held_out_views_and_rarely_fires_on_backgrounds(trained, backgrounds):
    comps = _composites(trained, backgrounds)
    hits = 0
    for img, expected in comps:
        dets = trained.detect(img, scale_factor=1.1, min_neighbors=2)
        hits += any(iou(d, expected) >= 0.4 for d in dets)
    assert hits / len(comps) >= 0.75
    false = raw = scanned = 0
    for bg in backgrounds[1]:
        big = cv2.resize(bg, None, fx=1.6, fy=1.6)
        false += len(trained.detect(big, scale_factor=1.1, min_neighbors=2))
        raw += len(trained.detect(big, scale_factor=1.1, min_neighbors=0))
        scanned += windows_scanned(big.shape, trained.window, 1.1)
    assert false <= 6  # grouped detections on two held-out background crops
    assert raw / scanned < 1e-3


def test_pickle_round_trip(trained, tmp_path):
    import pickle

    trained.detector()
    clone = pickle.loads(pickle.dumps(trained))
    np.testing.assert_array_equal(
        clone.predict(trained.positives_), trained.predict(trained.positives_)
    )
    assert not clone.detector().empty()


def test_operating_points_group_raw_windows_like_opencv(trained, backgrounds):
    from curiosa.detectors.cascade import _grouped, evaluate_detector

    det = trained.detector()
    for bg in backgrounds[1]:
        g = cv2.cvtColor(cv2.resize(bg, None, fx=1.6, fy=1.6), cv2.COLOR_RGB2GRAY)
        raw = det.detectMultiScale(g, 1.1, 0)
        for k in (0, 1, 2, 4):
            ours = sorted(_grouped(raw, k))
            cv = sorted(tuple(int(v) for v in b)
                        for b in np.asarray(det.detectMultiScale(g, 1.1, k)).reshape(-1, 4))
            assert len(ours) == len(cv)  # the same windows, up to a pixel of rounding
            for a, b in zip(ours, cv, strict=True):
                assert np.abs(np.subtract(a, b)).max() <= 1
    views = [coil_view(FIX / f"obj26__{a}.png") for a in TEST_VIEWS]
    ev = evaluate_detector(trained, views, backgrounds[1], backgrounds[1],
                           composites_per_view=3, min_neighbors=2, neighbour_sweep=(2, 4, 8),
                           rng=np.random.default_rng(3))
    ops = ev["operating_points"]
    assert [o["min_neighbors"] for o in ops] == [2, 4, 8]
    assert ops[0]["detection_rate"] == ev["detection_rate"]
    assert ops[0]["fp_image_rate"] == ev["fp_image_rate"]
    # more neighbours needed: never more detections, never more false positives
    for a, b in zip(ops[:-1], ops[1:], strict=True):
        assert b["detection_rate"] <= a["detection_rate"]
        assert b["fp_image_rate"] <= a["fp_image_rate"]
