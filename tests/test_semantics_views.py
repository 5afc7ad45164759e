"""Issue 5: shading-normalised colour features, per-view weights and the per-view
description rule (majority / learned fraction of views), for the learner and baselines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from curiosa import load_image
from curiosa.semantics import WordLearner
from curiosa.semantics.baselines import CentroidBaseline, PrototypeOracle
from curiosa.semantics.classifier import GaussianWords
from curiosa.semantics.coil import (
    feature_space,
    image_features,
    lab_to_rgb,
    merge_clusters,
    rgb_to_lab,
)
from curiosa.semantics.core import Corpus, Observation, ObservationError, check_features

COIL = Path(__file__).parent / "fixtures" / "coil"


def test_shade_space_ignores_dimming():
    # a surface dimmed by a shading factor keeps a', b' (cube-root law), CIELAB does not
    rgb = np.array([[230.0, 200.0, 30.0], [200.0, 40.0, 40.0]])
    lit = rgb_to_lab(rgb)
    dim = rgb_to_lab(rgb * 0.75)  # about half the light (sRGB gamma), L* stays >= 30
    f_lit, f_dim = feature_space(lit, "shade"), feature_space(dim, "shade")
    drift_lab = np.linalg.norm(lit[:, 1:] - dim[:, 1:], axis=1)
    drift_shade = np.linalg.norm(f_lit[:, 1:] - f_dim[:, 1:], axis=1)
    assert np.all(drift_shade < 0.25 * drift_lab)
    assert np.allclose(f_lit[:, 0], lit[:, 0])  # lightness itself is kept
    # mid-tones (L* = 60) are unchanged; "lab" is the identity
    mid = np.array([[60.0, 20.0, -10.0]])
    assert np.allclose(feature_space(mid, "shade"), mid)
    assert np.allclose(feature_space(lit, "lab"), lit)
    with pytest.raises(ValueError):
        feature_space(lit, "hsv")


def test_holes_of_background_are_dropped():
    img = load_image(COIL / "obj97__0.png")  # the pitcher: turntable seen in the handle
    x0, _ = image_features(img, space="lab", k_l=1.0, holes=False)
    x1, _ = image_features(img, space="lab", k_l=1.0, holes=True)
    dark = lambda x: (x[:, 0] < 13) & (np.hypot(x[:, 1], x[:, 2]) < 6)  # noqa: E731
    assert dark(x0).any() and not dark(x1).any()


def test_merge_keeps_per_view_areas():
    lab = np.array([[50, 0, 0], [52, 0, 0], [50, 60, 40]], float)
    area = np.array([[3.0, 0.0], [0.0, 1.0], [2.0, 0.0]])
    c, w = merge_clusters(lab, area, merge=8)
    assert w.shape == (2, 2)
    assert np.allclose(w[0], [3.0, 1.0]) and np.allclose(w[1], [2.0, 0.0])
    c1, w1 = merge_clusters(lab, area.sum(axis=1), merge=8)
    assert np.allclose(c, c1) and np.allclose(w.sum(axis=1), w1)


def test_check_features_accepts_per_view_weights():
    x, w = check_features([[1.0, 2.0], [3.0, 4.0]], [[0.5, 0.0], [0.0, 0.5]])
    assert w.shape == (2, 2)
    with pytest.raises(ObservationError):
        check_features([[1.0, 2.0], [3.0, 4.0]], [[0.5, 0.0, 1.0]])
    o = Observation(x, ("a",), w)
    assert Observation.from_dict(o.to_dict()).weights.shape == (2, 2)


def _clf(views: str, n_words: int = 2) -> GaussianWords:
    c = GaussianWords(min_share=0.01, learn_thresholds=True, reject=None, views=views)
    c.n_words_ = n_words
    return c


def test_view_shares_and_majority_statistic():
    # one observation, three views; word 1 covers 40 % of view 0 only
    lab = np.array([0, 1, 0, 0])
    wv = np.array([[0.6, 0, 0], [0.4, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    c = _clf("majority")
    v3 = c.view_shares(lab, wv, np.zeros(4, dtype=np.int64), 1)
    assert v3.shape == (1, 3, 2)
    assert np.allclose(v3[0, :, 1], [0.4, 0, 0]) and np.allclose(v3[0, :, 0], [0.6, 1, 1])
    # pooled, word 1 has 0.4 / 3 = 13 %: said with a 10 % threshold
    pooled = c.shares(lab, wv.sum(axis=1), np.zeros(4, dtype=np.int64), 1)
    assert pooled[0, 1] == pytest.approx(0.4 / 3)
    # by views: "any view" sees it, "half of the views" does not
    assert c.view_statistic(v3, 0.0)[0, 1] == pytest.approx(0.4)
    assert c.view_statistic(v3, 0.5)[0, 1] == 0.0
    c.thresholds_ = np.array([0.1, 0.1])
    assert c.said(v3)[0].tolist() == [True, False]
    c.fractions_ = np.array([0.5, 0.0])
    assert c.said(v3)[0].tolist() == [True, True]


def test_views_with_no_weight_are_ignored():
    # observation 0 has two views, observation 1 only one (zero-padded column)
    lab = np.array([0, 1, 0])
    wv = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    obs = np.array([0, 0, 1])
    c = _clf("majority")
    v3 = c.view_shares(lab, wv, obs, 2)
    assert np.isnan(v3[1, 1]).all() and np.allclose(v3[1, 0], [1.0, 0.0])
    st = c.view_statistic(v3, 1.0)  # "all views": word 0 is in all of obs 1's views
    assert st[1, 0] == 1.0 and st[0, 0] == 0.0


def test_learned_fraction_prefers_any_view_when_it_explains_the_tags():
    # word 1 is said of the observations where it covers one view of three, never of
    # those where it covers nothing: only a small fraction of views explains that
    rng = np.random.default_rng(0)
    q_n = 12
    v3 = np.zeros((q_n, 3, 2))
    v3[:, :, 0] = 1.0
    truth = np.zeros((q_n, 2), dtype=bool)
    truth[:, 0] = True
    for q in range(0, q_n, 2):
        g = rng.integers(3)
        v3[q, g, 1] = 0.3
        v3[q, g, 0] = 0.7
        truth[q, 1] = True
    c = _clf("learned")
    c.fit_thresholds(v3, truth)
    assert c.fractions_[1] < 0.5
    assert (c.said(v3) == truth).all()
    m = _clf("majority")
    m.fit_thresholds(v3, truth)
    assert m.fractions_[1] == 0.5 and not (m.said(v3) == truth).all()
    # saved and read back
    c.fit(np.array([[0.0], [1.0]]), np.array([0, 1]), 2)
    back = GaussianWords.from_dict(c.to_dict())
    assert back.views == "learned" and np.allclose(back.fractions_, c.fractions_)


def _seen(colour_lab, rng, views=3, n=4):
    """An object whose colour ``colour_lab`` (with a white body) appears in every view."""
    xs, ws = [], []
    for g in range(views):
        for _ in range(n):
            xs.append(np.array([85.0, 0, 0]) + rng.normal(0, 1.5, 3))
            w = np.zeros(views)
            w[g] = 0.6 / n
            ws.append(w)
        xs.append(np.asarray(colour_lab, float) + rng.normal(0, 1.5, 3))
        w = np.zeros(views)
        w[g] = 0.4
        ws.append(w)
    return np.array(xs), np.array(ws)


def test_learner_and_baseline_take_per_view_weights(tmp_path):
    rng = np.random.default_rng(1)
    red, blue = (45.0, 60.0, 40.0), (35.0, 10.0, -45.0)
    wl = WordLearner(population=12, generations=15, seed=0, views="majority")
    cb = CentroidBaseline(views="majority")
    for colour, words in ((red, ["red", "white"]), (blue, ["blue", "white"])) * 3:
        x, w = _seen(colour, rng)
        wl.observe(x, words, w)
        cb.observe(x, words, w)
    wl.fit()
    cb.fit()
    assert wl.classifier_.views == "majority"
    x, w = _seen(red, rng)
    assert sorted(t for t, _ in wl.describe(x, w)) == ["red", "white"]
    assert sorted(t for t, _ in cb.describe(x, w)) == ["red", "white"]
    # red in one view of three only: the majority rule does not say it
    w1 = w.copy()
    red_rows = np.flatnonzero(np.linalg.norm(x - red, axis=1) < 10)
    w1[red_rows[1:]] = 0.0
    assert "red" not in [t for t, _ in wl.describe(x, w1)]
    back = WordLearner.load(wl.save(tmp_path / "w.json"))
    assert back.describe(x, w) == wl.describe(x, w)
    assert Corpus(wl.observations_).wv.shape[1] == 3


def test_thesis_config_pools_views_and_oracle_takes_a_space():
    assert WordLearner("thesis")._resolved()["views"] == "pool"
    assert WordLearner()._resolved()["views"] == "pool"
    from curiosa.errors import ParameterError

    with pytest.raises(ParameterError):
        WordLearner(views="all")._resolved()
    o = PrototypeOracle(space=lambda lab: feature_space(lab, "shade"))
    rng = np.random.default_rng(0)
    for colour, words in (((45.0, 60.0, 40.0), ["red", "white"]),
                          ((35.0, 10.0, -45.0), ["blue", "white"])) * 2:
        x, w = _seen(colour, rng)
        o.observe(feature_space(x, "shade"), words, w)
    o.fit()
    x, w = _seen((45.0, 60.0, 40.0), rng)
    assert sorted(t for t, _ in o.describe(feature_space(x, "shade"), w)) == ["red", "white"]
    assert lab_to_rgb(np.array([50.0, 0, 0])).shape == (3,)
