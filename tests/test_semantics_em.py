"""The EM refinement of the word models (``refine="em"``, issue 5) and its baseline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from semantics_support import PROTOS, make_object, make_world

from curiosa.errors import ParameterError
from curiosa.semantics import WordLearner, mixture_words
from curiosa.semantics.baselines import MixtureBaseline
from curiosa.semantics.classifier import GaussianWords
from curiosa.semantics.core import Corpus, Observation, check_features

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
FAST = dict(population=16, generations=12, patience=6)


def _corpus(world):
    obs = []
    for x, w, words in world:
        fx, fw = check_features(x, w)
        obs.append(Observation(fx, tuple(words), fw))
    return Corpus(obs)


def test_em_shares_features_only_among_the_words_said_with_them():
    c = _corpus(make_world(3, 30))
    clf = mixture_words(c.X, c.allowed, c.w)
    r = clf.resp_
    assert r.shape == c.allowed.shape
    assert np.all(r[~c.allowed] == 0.0)
    assert np.allclose(r.sum(axis=1), 1.0)
    # every word's mean lands on its prototype, though each object says two words and
    # holds an unnamed shadow patch
    for k, word in enumerate(c.words):
        assert np.linalg.norm(clf.means_[k] - np.array(PROTOS[word])) < 4.0, word
    assert 1 <= clf.em_iters_ <= 40


def test_em_ignores_features_of_untagged_observations():
    world = make_world(4, 20)
    c = _corpus(world)
    base = mixture_words(c.X, c.allowed, c.w)
    x, w = make_object(np.random.default_rng(9), ["red"])
    c2 = _corpus(world + [(x + 40.0, w, ())])  # an untagged, far-off object
    more = mixture_words(c2.X, c2.allowed, c2.w)
    assert np.allclose(more.means_, base.means_)
    assert np.all(more.resp_[-len(x):] == 0.0)


def test_ridge_is_a_fraction_of_the_feature_variance():
    c = _corpus(make_world(5, 20))
    var = np.mean(np.average((c.X - np.average(c.X, axis=0, weights=c.w)) ** 2, axis=0,
                             weights=c.w))
    for shrink in (0.0, 0.2, 0.5):
        clf = mixture_words(c.X, c.allowed, c.w, shrink=shrink)
        assert clf.ridge == pytest.approx(shrink * var)
    # the ridge is added to every eigenvalue of the fitted covariance
    g0 = GaussianWords(covariance="full", var_floor=1e-9).fit(c.X, c.allowed.argmax(1),
                                                              c.n_words, c.w)
    g1 = GaussianWords(covariance="full", var_floor=1e-9, ridge=50.0).fit(
        c.X, c.allowed.argmax(1), c.n_words, c.w)
    ev0 = np.linalg.eigvalsh(g0.covs_)
    ev1 = np.linalg.eigvalsh(g1.covs_)
    assert np.allclose(ev1, ev0 + 50.0)


def test_em_start_from_a_belief():
    c = _corpus(make_world(6, 24))
    lab = np.full(len(c.X), -1)
    clf = GaussianWords(covariance="full", prior="weight").fit_em(
        c.X, c.allowed, c.w, labels=lab, iters=1)
    uni = GaussianWords(covariance="full", prior="weight").fit_em(c.X, c.allowed, c.w,
                                                                   iters=1)
    assert np.allclose(clf.means_, uni.means_)  # -1 everywhere = the uniform start
    # a belief that puts everything on the first allowed word starts elsewhere
    first = c.allowed.argmax(axis=1)
    other = GaussianWords(covariance="full", prior="weight").fit_em(
        c.X, c.allowed, c.w, labels=first, iters=1)
    assert not np.allclose(other.means_, uni.means_)


def test_learner_refines_by_default_and_not_in_thesis_config():
    world = make_world(0, 24)
    fits = {}
    for kw in (dict(), dict(refine=None), dict(config="thesis")):
        wl = WordLearner(seed=0, **FAST, **kw)
        for x, w, words in world:
            wl.observe(x, words, w)
        fits[str(kw)] = wl.fit()
    ref, raw, th = fits["{}"], fits["{'refine': None}"], fits["{'config': 'thesis'}"]
    assert ref.classifier_.covariance == "full" and ref.classifier_.ridge > 0
    assert raw.classifier_.covariance == "diag" and raw.classifier_.ridge == 0
    assert th.classifier_.ridge == 0
    # the search is the same; only the word models differ
    assert np.array_equal(ref.assignment_, raw.assignment_)
    x, w = make_object(np.random.default_rng(11), ["blue", "yellow"])
    assert sorted(t for t, _ in ref.describe(x, w)) == ["blue", "yellow"]
    again = WordLearner.from_bytes(ref.to_bytes())
    assert again.describe(x, w) == ref.describe(x, w)
    assert again.classifier_.ridge == ref.classifier_.ridge


def test_refine_options_are_checked():
    with pytest.raises(ParameterError, match="refine"):
        WordLearner(refine="gmm")._resolved()
    with pytest.raises(ParameterError, match="shrink"):
        WordLearner(shrink=-0.1)._resolved()
    with pytest.raises(ParameterError, match="classifier"):
        WordLearner(refine="em", classifier="kernel")._resolved()
    # the config's refinement gives way to an option chosen explicitly
    assert WordLearner(classifier="kernel")._resolved()["refine"] is None
    assert WordLearner(support=1)._resolved()["refine"] is None
    assert WordLearner()._resolved()["refine"] == "em"


@pytest.mark.skipif(not (SHARED / "coil100" / "tags-train.csv").is_file(),
                    reason="needs ../shared/data/coil100")
def test_refinement_beats_the_bare_belief_on_real_coil_objects():
    from curiosa.semantics.experiments import CoilData, cross_validate

    data = CoilData.load(SHARED / "coil100")
    acc = {}
    for name, mk in (("em", lambda: WordLearner(seed=0)),
                     ("none", lambda: WordLearner(seed=0, refine=None)),
                     ("mixture", MixtureBaseline)):
        acc[name] = cross_validate(mk, data, "colour", folds=5, repeats=1)["exact"]
    # measured 65.8 / 60.5 / 68.4 % (one 5-fold split)
    assert acc["em"] > acc["none"] + 0.02
    assert acc["mixture"] > acc["none"]


def test_em_input_errors_name_the_problem():
    c = _corpus(make_world(7, 10))
    with pytest.raises(ParameterError, match="features"):
        mixture_words(c.X[:, :, None], c.allowed, c.w)
    with pytest.raises(ParameterError, match="allowed"):
        mixture_words(c.X, c.allowed[:-1], c.w)
    with pytest.raises(ParameterError, match="allowed"):
        mixture_words(c.X, c.allowed.astype(int), c.w)
    with pytest.raises(ParameterError, match="weights"):
        mixture_words(c.X, c.allowed, -c.w)
    with pytest.raises(ParameterError, match="labels"):
        mixture_words(c.X, c.allowed, c.w, labels=np.full(len(c.X), c.n_words))
    with pytest.raises(ParameterError, match="shrink"):
        mixture_words(c.X, c.allowed, c.w, shrink=-1.0)
    with pytest.raises(ParameterError, match="iters"):
        GaussianWords().fit_em(c.X, c.allowed, c.w, iters=0)


def test_a_learner_saved_before_the_refinement_still_loads():
    """Saved state without ``refine`` / ``shrink`` / ``ridge`` (sessions up to 12) loads,
    describes as saved, and refits with today's defaults."""
    import json

    world = make_world(2, 20)
    wl = WordLearner(seed=0, refine=None, **FAST)
    for x, w, words in world:
        wl.observe(x, words, w)
    wl.fit()
    d = json.loads(wl.to_bytes())
    for k in ("refine", "shrink", "components"):  # components: session 15
        del d["params"][k]
    del d["state"]["classifier"]["ridge"]
    old = WordLearner.from_dict(d)
    x, w = make_object(np.random.default_rng(3), ["red", "white"])
    assert old.describe(x, w) == wl.describe(x, w)
    assert old.classifier_.ridge == 0.0
    assert old.fit().classifier_.ridge > 0  # refitted with the default refinement
