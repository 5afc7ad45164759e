"""Full-covariance word Gaussians (``covariance="full"``, issue 5)."""

from __future__ import annotations

import numpy as np
import pytest
from semantics_support import PROTOS, make_object, make_world

from curiosa.errors import ParameterError
from curiosa.semantics import WordLearner
from curiosa.semantics.classifier import GaussianWords, classifier_from_dict
from curiosa.semantics.core import Corpus, Observation, check_features

FAST = dict(population=16, generations=12, patience=6)


def _corpus(seed=5, n=10):
    obs = []
    for x, w, words in make_world(seed, n):
        fx, fw = check_features(x, w)
        obs.append(Observation(fx, tuple(words), fw))
    return Corpus(obs)


def _belief(corpus):
    protos = np.array([PROTOS[w] for w in corpus.words])
    d = np.linalg.norm(corpus.X[:, None] - protos[None], axis=2)
    d[~corpus.allowed] = np.inf
    return np.where(d.min(axis=1) < 15, d.argmin(axis=1), -1)


def _line_word():
    """One word whose examples lie along the diagonal a* = b* (two colour regions)."""
    t = np.linspace(-30, 30, 13)
    X = np.stack([np.full_like(t, 50.0), t, t], axis=1)
    return X, np.zeros(len(X), dtype=np.int64)


def test_full_covariance_follows_the_examples_and_diag_does_not():
    X, lab = _line_word()
    full = GaussianWords(reject=None, covariance="full").fit(X, lab, 1)
    diag = GaussianWords(reject=None).fit(X, lab, 1)
    on, off = np.array([[50.0, 20, 20]]), np.array([[50.0, 20, -20]])  # same distance
    assert full._scores(on)[0][0, 0] > full._scores(off)[0][0, 0] + 5
    assert diag._scores(on)[0][0, 0] == pytest.approx(diag._scores(off)[0][0, 0])
    # the floor holds along every principal axis, the variance along the line is kept
    ev = np.linalg.eigvalsh(full.covs_[0])
    assert ev.min() == pytest.approx(full.var_floor)
    assert ev.max() == pytest.approx(2 * np.var(X[:, 1]))
    assert np.allclose(full.vars_[0], np.diag(full.covs_[0]))


def test_full_covariance_held_out_matches_refitting_without_the_observation():
    corpus = _corpus()
    a = _belief(corpus)
    clf = GaussianWords(reject=None, held_out_fallback=False, covariance="full")
    got, ll = clf.predict_held_out(corpus.X, a, corpus.n_words, corpus.w, corpus.obs,
                                   return_loglik=True)
    for q in range(len(corpus.observations)):
        mine = corpus.obs == q
        ref = GaussianWords(reject=None, covariance="full").fit(
            corpus.X, np.where(mine, -1, a), corpus.n_words, corpus.w)
        lab_ref = ref.predict(corpus.X[mine])[0]
        assert np.array_equal(got[mine], lab_ref)
        ll_ref = ref._scores(corpus.X[mine])[0]
        fin = np.isfinite(ll_ref)
        assert np.array_equal(fin, np.isfinite(ll[mine]))
        assert np.allclose(ll[mine][fin], ll_ref[fin])


def test_diagonal_default_is_unchanged_by_the_option():
    corpus = _corpus(6, 8)
    a = _belief(corpus)
    base = GaussianWords(reject=None)
    _, ll = base.predict_held_out(corpus.X, a, corpus.n_words, corpus.w, corpus.obs,
                                  return_loglik=True)
    diag = GaussianWords(reject=None, covariance="diag")
    _, ll2 = diag.predict_held_out(corpus.X, a, corpus.n_words, corpus.w, corpus.obs,
                                   return_loglik=True)
    assert np.array_equal(ll, ll2)
    assert WordLearner().get_params()["covariance"] is None
    assert WordLearner()._resolved()["covariance"] == "diag"
    assert WordLearner("thesis")._resolved()["covariance"] == "diag"


def test_full_covariance_learner_describes_and_roundtrips():
    wl = WordLearner(**FAST, covariance="full")
    for x, w, words in make_world(0, 16):
        wl.observe(x, words, w)
    wl.fit()
    assert wl.classifier_.covariance == "full"
    x, w = make_object(np.random.default_rng(4), ["green", "white"])
    assert sorted(t for t, _ in wl.describe(x, w)) == ["green", "white"]
    back = WordLearner.from_bytes(wl.to_bytes())
    assert back.describe(x, w) == wl.describe(x, w)
    c = classifier_from_dict(wl.classifier_.to_dict())
    assert np.allclose(c.precs_, wl.classifier_.precs_)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(covariance="spherical"), "covariance"),
        (dict(covariance="full", classifier="kernel"), "covariance"),
    ],
)
def test_bad_covariance_raises(kw, match):
    with pytest.raises(ParameterError, match=match):
        WordLearner(**kw).observe([[1.0, 2.0, 3.0]], ["red"]).fit()
    with pytest.raises(ValueError, match="covariance"):
        GaussianWords(covariance="spherical")
