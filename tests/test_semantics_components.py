"""Words as mixtures of Gaussians (``components``, issue 5): a word whose examples form
separate clusters ("warm": reds and yellows) is several Gaussians."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from curiosa.errors import ParameterError
from curiosa.semantics import WordLearner, mixture_words
from curiosa.semantics.classifier import WordMixture, classifier_from_dict
from curiosa.semantics.core import Corpus, Observation, check_features

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
FAST = dict(population=16, generations=12, patience=6)


def _two_cluster_world(n: int = 24, seed: int = 0):
    """Objects named "split" are either at x = -30 or x = +30 (two tight clusters);
    objects named "middle" are at x = 0, broader. One word per object."""
    rng = np.random.default_rng(seed)
    world = []
    for i in range(n):
        word = "split" if i % 2 else "middle"
        centre = (30.0 if i % 4 == 1 else -30.0) if word == "split" else 0.0
        sd = 2.0 if word == "split" else 6.0
        x = np.column_stack([rng.normal(centre, sd, 6), rng.normal(0, 1, 6),
                             rng.normal(0, 1, 6)])
        world.append((x, np.full(6, 1 / 6), (word,)))
    return world


def _corpus(world) -> Corpus:
    obs = []
    for x, w, words in world:
        fx, fw = check_features(x, w)
        obs.append(Observation(fx, tuple(words), fw))
    return Corpus(obs)


# features in the tail of "middle" (2.3 of its standard deviations out), far from either
# cluster of "split" but within the one broad Gaussian of "split"
TAIL = np.array([[14.0, 0.0, 0.0], [-14.0, 0.0, 0.0]])


def test_bic_splits_only_the_word_with_two_clusters():
    c = _corpus(_two_cluster_world())
    clf = mixture_words(c.X, c.allowed, c.w, shrink=0.0, components="bic")
    assert isinstance(clf, WordMixture)
    per_word = np.bincount(clf.owner_, minlength=c.n_words)
    assert per_word[c.words.index("split")] == 2
    assert per_word[c.words.index("middle")] == 1
    # the word-level moments are the mixture's: "split" is centred between its clusters
    k = c.words.index("split")
    assert abs(clf.means_[k, 0]) < 3.0 and np.sqrt(clf.vars_[k, 0]) > 25.0


def test_a_mixture_word_no_longer_covers_the_gap_between_its_clusters():
    c = _corpus(_two_cluster_world())
    one = mixture_words(c.X, c.allowed, c.w, shrink=0.0)
    mix = mixture_words(c.X, c.allowed, c.w, shrink=0.0, components=2)
    middle, split = c.words.index("middle"), c.words.index("split")
    assert (one.predict(TAIL)[0] == split).all()  # one broad Gaussian wins the tail
    assert (mix.predict(TAIL)[0] == middle).all()
    # the clusters themselves stay "split"
    assert (mix.predict(np.array([[30.0, 0, 0], [-30.0, 0, 0]]))[0] == split).all()


def test_a_fixed_number_needs_enough_features_per_component():
    c = _corpus(_two_cluster_world(n=4))  # "split" wins 12 features: not 5 for each of 3
    clf = mixture_words(c.X, c.allowed, c.w, components=3)
    assert np.bincount(clf.owner_, minlength=c.n_words)[c.words.index("split")] == 1


def test_a_saved_mixture_describes_as_before():
    c = _corpus(_two_cluster_world())
    clf = mixture_words(c.X, c.allowed, c.w, components="bic")
    again = classifier_from_dict(clf.to_dict())
    assert isinstance(again, WordMixture)
    probe = np.vstack([TAIL, c.X[:10]])
    lab, post = clf.predict(probe)
    lab2, post2 = again.predict(probe)
    assert np.array_equal(lab, lab2) and np.allclose(post, post2)
    with pytest.raises(NotImplementedError, match="mixture_words"):
        again.fit(c.X, np.zeros(len(c.X), int), c.n_words)


def test_learner_with_components_describes_and_round_trips():
    wl = WordLearner(seed=0, components="bic", **FAST)
    for x, w, words in _two_cluster_world():
        wl.observe(x, words, w)
    wl.fit()
    assert isinstance(wl.classifier_, WordMixture)
    assert [t for t, _ in wl.describe(TAIL, [0.5, 0.5])] == ["middle"]
    again = WordLearner.from_bytes(wl.to_bytes())
    assert again.describe(TAIL, [0.5, 0.5]) == wl.describe(TAIL, [0.5, 0.5])
    assert abs(wl.meaning("split")["mean"][0]) < 3.0
    # the default is one Gaussian per word
    plain = WordLearner(seed=0, **FAST)
    for x, w, words in _two_cluster_world():
        plain.observe(x, words, w)
    assert not isinstance(plain.fit().classifier_, WordMixture)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "aic", None])
def test_components_are_checked(bad):
    c = _corpus(_two_cluster_world(n=8))
    with pytest.raises(ParameterError, match="components"):
        mixture_words(c.X, c.allowed, c.w, components=bad)
    if bad is not None:  # None = the config's value
        with pytest.raises(ParameterError, match="components"):
            WordLearner(components=bad)._resolved()


def test_components_need_the_em_refinement():
    with pytest.raises(ParameterError, match="refine"):
        WordLearner(config="thesis", components="bic")._resolved()
    with pytest.raises(ParameterError, match="refine"):
        WordLearner(refine=None, components=2)._resolved()
    assert WordLearner(config="thesis")._resolved()["components"] == 1


@pytest.mark.skipif(not (SHARED / "coil100" / "tags-train.csv").is_file(),
                    reason="needs ../shared/data/coil100")
def test_on_real_coil_objects_warm_and_cool_get_several_gaussians():
    """warm / cool / neutral from the 38 tagged COIL objects: BIC gives "warm" (reds and
    yellows) and "cool" (greens and blues) more than one Gaussian and "neutral" one."""
    from curiosa.semantics.baselines import MixtureBaseline
    from curiosa.semantics.experiments import CoilData

    data = CoilData.load(SHARED / "coil100")
    m = MixtureBaseline(components="bic")
    for o in data.objects:
        x, w = data.features[o.number]
        m.observe(x, o.words("temperature"), w)
    m.fit()
    per_word = dict(zip(m.words_, np.bincount(m.model_.owner_, minlength=3), strict=True))
    assert per_word["warm"] >= 2 and per_word["cool"] >= 2 and per_word["neutral"] == 1
