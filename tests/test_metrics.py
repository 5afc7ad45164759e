"""Metrics against values computed by hand on small masks."""

from __future__ import annotations

import numpy as np
import pytest

from curiosa.errors import ParameterError
from curiosa.metrics import (
    PRF,
    MapMetrics,
    f_beta,
    map_scores,
    mean_prf,
    normalize_map,
    thesis_prf,
)


def _gt4() -> np.ndarray:
    gt = np.zeros((4, 4), bool)
    gt[:2, :2] = True  # 4 object pixels
    return gt


def test_thesis_prf_hand_computed():
    gt = _gt4()
    pred = np.zeros((4, 4), bool)
    pred[0, :2] = True
    pred[1, 0] = True  # 3 of the 4 object pixels
    pred[3, 1:] = True  # 3 background pixels
    s = thesis_prf(pred, gt)
    # tp = 3, |pred| = 6, |gt| = 4: P = 0.5, R = 0.75, F = 1.5*0.5*0.75 / (0.25 + 0.75)
    assert s.precision == pytest.approx(0.5)
    assert s.recall == pytest.approx(0.75)
    assert s.f == pytest.approx(0.5625)
    # beta^2 = 0.3: 1.3 * 0.375 / (0.15 + 0.75)
    assert f_beta(pred, gt) == pytest.approx(0.4875 / 0.9)


def test_thesis_prf_perfect_and_alpha_one_is_f1():
    gt = _gt4()
    assert thesis_prf(gt, gt) == PRF(1.0, 1.0, 1.0)
    pred = np.zeros((4, 4), bool)
    pred[:2, :] = True  # 8 px, tp = 4: P = 0.5, R = 1
    assert thesis_prf(pred, gt, alpha=1.0).f == pytest.approx(2 * 0.5 / 1.5)


@pytest.mark.parametrize(
    ("pred_any", "gt_any", "expected"),
    [
        (False, True, PRF(0.0, 0.0, 0.0)),  # nothing found: no credit
        (False, False, PRF(1.0, 1.0, 1.0)),  # nothing to find, nothing found
        (True, False, PRF(0.0, 1.0, 0.0)),  # false alarm on an empty mask
    ],
)
def test_thesis_prf_empty_cases(pred_any, gt_any, expected):
    pred = np.zeros((3, 3), bool)
    gt = np.zeros((3, 3), bool)
    pred[1, 1] = pred_any
    gt[0, 0] = gt_any
    assert thesis_prf(pred, gt) == expected


def test_thesis_prf_disjoint_is_zero():
    gt = _gt4()
    assert thesis_prf(~gt, gt) == PRF(0.0, 0.0, 0.0)


def test_thesis_prf_rejects_bad_shapes_and_alpha():
    with pytest.raises(ParameterError, match="same shape"):
        thesis_prf(np.zeros((3, 3), bool), np.zeros((3, 4), bool))
    with pytest.raises(ParameterError, match="alpha"):
        thesis_prf(np.zeros((3, 3), bool), np.zeros((3, 3), bool), alpha=0)


def test_mean_prf_averages_each_separately():
    m = mean_prf([PRF(1.0, 0.5, 0.8), PRF(0.0, 0.5, 0.0)])
    assert m == PRF(0.5, 0.5, 0.4)
    assert np.isnan(mean_prf([]).f)


def test_map_scores_hand_computed():
    gt = _gt4()
    sal = np.zeros((4, 4), np.float32)
    sal[:2, :2] = 1.0
    sal[3, 3] = 0.6
    s = map_scores(sal, gt)
    # adaptive threshold 2 * mean = 2 * 4.6 / 16 = 0.575: 5 px predicted, tp = 4
    # P = 0.8, R = 1, F_beta = 1.3 * 0.8 / (0.3 * 0.8 + 1)
    assert s.fbeta_adaptive == pytest.approx(1.04 / 1.24)
    assert s.mae == pytest.approx(0.6 / 16)
    # a threshold above 0.6 keeps exactly the object: max F = 1
    assert s.fbeta_curve.max() == pytest.approx(1.0)
    assert s.fbeta_curve.shape == s.precision_curve.shape == s.e_curve.shape == (256,)
    assert 0.0 <= s.s_measure <= 1.0
    assert 0.0 <= s.e_adaptive <= 1.0


def test_map_scores_perfect_and_constant_maps():
    gt = _gt4()
    perfect = map_scores(gt.astype(np.float64), gt)
    assert perfect.mae == 0.0
    assert perfect.fbeta_adaptive == pytest.approx(1.0)
    assert perfect.s_measure == pytest.approx(1.0)
    assert perfect.e_adaptive == pytest.approx(1.0)
    # empty mask: S-measure is 1 - mean(map); a constant map is not stretched
    flat = map_scores(np.full((4, 4), 0.25), np.zeros((4, 4), bool))
    assert flat.s_measure == pytest.approx(0.75)
    assert flat.mae == pytest.approx(0.25)


def test_map_scores_min_max_normalisation():
    gt = _gt4()
    sal = np.where(gt, 0.6, 0.2)  # stretched to 1 / 0 -> perfect
    assert map_scores(sal, gt).mae == pytest.approx(0.0)
    assert map_scores(sal, gt, normalize=False).mae == pytest.approx(0.2 * 12 / 16 + 0.4 * 4 / 16)
    with pytest.raises(ParameterError, match=r"\[0, 1\]"):
        map_scores(sal * 3, gt, normalize=False)
    np.testing.assert_allclose(normalize_map(np.array([[2.0, 4.0]])), [[0.0, 1.0]])
    with pytest.raises(ParameterError, match="NaN"):
        normalize_map(np.array([[np.nan, 1.0]]))


def test_map_metrics_merge_equals_add_and_summary():
    rng = np.random.default_rng(3)
    gt = _gt4()
    scores = [map_scores(rng.random((4, 4)), gt) for _ in range(4)]
    whole = MapMetrics()
    for s in scores:
        whole.add(s)
    a, b = MapMetrics(), MapMetrics()
    for s in scores[:2]:
        a.add(s)
    for s in scores[2:]:
        b.add(s)
    a.merge(b)
    sa, sw = a.summary(), whole.summary()
    for key in ("fbeta_adaptive", "fbeta_max", "mae", "s_measure", "e_adaptive", "e_mean"):
        assert sa[key] == pytest.approx(sw[key])
    assert sw["n"] == 4
    assert sw["mae"] == pytest.approx(np.mean([s.mae for s in scores]))
    # max-F is the max of the mean curve, never above the mean of per-image maxima
    assert sw["fbeta_max"] <= np.mean([s.fbeta_curve.max() for s in scores]) + 1e-12
    assert len(sw["pr_curve"]["precision"]) == 256
    assert np.isnan(MapMetrics().summary()["mae"])


def test_paired_difference():
    from curiosa.errors import ParameterError
    from curiosa.metrics import paired_difference

    a = np.array([0.5, 0.7, 0.9, np.nan])
    b = np.array([0.4, 0.6, 0.8, 0.3])
    mean, lo, hi = paired_difference(a, b)  # the NaN pair is dropped
    assert mean == pytest.approx(0.1) and lo == pytest.approx(0.1) and hi == pytest.approx(0.1)
    rng = np.random.default_rng(1)
    x = rng.random(400)
    mean, lo, hi = paired_difference(x + 0.05 + rng.normal(0, 0.2, 400), x)
    assert lo < mean < hi and lo > 0.0  # 0.05 over 400 pairs with sd 0.2: clearly ahead
    mean, lo, hi = paired_difference(x + rng.normal(0, 0.2, 400), x)
    assert lo < 0.0 < hi
    with pytest.raises(ParameterError, match="1-D of one length"):
        paired_difference(np.zeros(3), np.zeros(4))
