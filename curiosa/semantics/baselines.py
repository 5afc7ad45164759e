"""Baselines a user might try instead of evolving beliefs (issue 5), on the same features.

All describe a subject the way :class:`~.learner.WordLearner` does (each feature gets at
most one word; a word is said when its features cover at least its learned share of the
subject's area, thresholds fitted on the training observations), so only the way
features are linked to words differs.

- :class:`CooccurrenceBaseline` — cross-situational learning by counting: the feature
  space is quantised (k-means codebook over all training features); for every code and
  word, the area of that code seen with the word; a code names the word with the highest
  ``P(code | word) / P(code)`` (association above chance), if that ratio exceeds 1.
- :class:`CentroidBaseline` — nearest centroid per word: the centroid of a word is the
  area-weighted mean of every feature observed with it; each feature takes the nearest
  centroid.
- :class:`MixtureBaseline` — a Gaussian mixture with one component per word, fitted by
  EM over every feature, each shared among the words said with it (multiple-instance
  learning): the default learner's refinement (``refine="em"``) started from a uniform
  belief instead of the GA's, so it shows what the GA itself brings.
"""

from __future__ import annotations

import numpy as np

from .classifier import GaussianWords, mixture_words
from .core import Corpus, Observation, check_features, check_words, view_weights

__all__ = ["CooccurrenceBaseline", "CentroidBaseline", "MixtureBaseline"]


def _describe_with(clf: GaussianWords, lab: np.ndarray, w: np.ndarray, words) -> list:
    """The words ``clf``'s description rule says about one subject whose features got
    the word indices ``lab`` (weights (n,) or per view (n, g)), with their shares."""
    wv = view_weights(w)
    wv = wv / wv.sum()
    obs = np.zeros(len(lab), dtype=np.int64)
    sh = clf.describe_shares(lab, wv, obs, 1)
    said = clf.said(sh)[0]
    pooled = clf.shares(lab, wv.sum(axis=1), obs, 1)[0]
    return [(words[k], float(pooled[k])) for k in np.flatnonzero(said)]


class _Base:
    """Shared by the baselines: observations, and the learner's description rule.

    Parameters
    ----------
    views : {"pool", "majority", "learned"}
        How per-view weights are combined (:class:`~.classifier.GaussianWords`); give
        the same as the learner so that only the feature-to-word link differs.
    log_margin : bool
        Learned thresholds at the geometric mean of the widest gap, as the default
        learner (:class:`~.classifier.GaussianWords`).
    """

    def __init__(self, seed: int = 0, views: str = "pool", log_margin: bool = True) -> None:
        self.seed = seed
        self.views = views
        self.log_margin = log_margin
        self.observations_: list[Observation] = []

    def observe(self, features, utterances, weights=None):
        dim = self.observations_[0].features.shape[1] if self.observations_ else None
        x, w = check_features(features, weights, dim)
        self.observations_.append(Observation(x, check_words(utterances), w))
        return self

    def _label(self, X: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _fit_thresholds(self, c: Corpus) -> None:
        lab = self._label(c.X)
        self._clf = GaussianWords(min_share=0.01, learn_thresholds=True, views=self.views,
                                  log_margin=self.log_margin)
        self._clf.n_words_ = c.n_words
        sh = self._clf.describe_shares(lab, c.wv, c.obs, len(c.observations))
        self._clf.fit_thresholds(sh[c.tagged], c.U[c.tagged])

    def describe(self, features, weights=None) -> list[tuple[str, float]]:
        x, w = check_features(features, weights)
        return _describe_with(self._clf, self._label(x), w, self.words_)


class CooccurrenceBaseline(_Base):
    """Cross-situational co-occurrence counting over a k-means colour codebook.

    Parameters
    ----------
    n_codes : int
        Codebook size (capped by the number of training features).
    """

    def __init__(
        self, n_codes: int = 48, seed: int = 0, views: str = "pool", log_margin: bool = True
    ) -> None:
        super().__init__(seed, views, log_margin)
        self.n_codes = n_codes

    def fit(self):
        from sklearn.cluster import KMeans

        c = Corpus(self.observations_)
        self.words_ = c.words
        k = int(min(self.n_codes, len(c.X)))
        km = KMeans(n_clusters=k, n_init=3, random_state=self.seed).fit(c.X, sample_weight=c.w)
        self._km = km
        code = km.labels_
        cnt = np.zeros((k, c.n_words))
        np.add.at(cnt, code, c.w[:, None] * c.allowed)
        p_code_word = cnt / np.maximum(cnt.sum(axis=0, keepdims=True), 1e-12)
        p_code = np.bincount(code, c.w, minlength=k) / c.w.sum()
        ratio = p_code_word / np.maximum(p_code[:, None], 1e-12)
        best = np.argmax(ratio, axis=1)
        self.code_word_ = np.where(ratio[np.arange(k), best] > 1.0, best, -1)
        self._fit_thresholds(c)
        return self

    def _label(self, X):
        return self.code_word_[self._km.predict(np.asarray(X, dtype=float))]


class CentroidBaseline(_Base):
    """Nearest centroid per word (centroid = area-weighted mean of the features seen with
    the word)."""

    def fit(self):
        c = Corpus(self.observations_)
        self.words_ = c.words
        wa = c.w[:, None] * c.allowed
        self.centroids_ = (wa.T @ c.X) / np.maximum(wa.sum(axis=0), 1e-12)[:, None]
        self._fit_thresholds(c)
        return self

    def _label(self, X):
        X = np.asarray(X, dtype=float)
        d = np.linalg.norm(X[:, None, :] - self.centroids_[None], axis=2)
        return np.argmin(d, axis=1)


class MixtureBaseline(_Base):
    """One Gaussian per word fitted by EM over every feature of the tagged observations
    (:func:`~.classifier.mixture_words`, uniform start), no belief search.

    Parameters
    ----------
    shrink : float
        Ridge as a fraction of the features' mean variance (as the learner's).
    components : int or "bic"
        Gaussians per word (as the learner's ``components``).
    """

    def __init__(
        self, shrink: float = 0.2, components: int | str = 1, seed: int = 0,
        views: str = "pool", log_margin: bool = True,
    ) -> None:
        super().__init__(seed, views, log_margin)
        self.shrink = shrink
        self.components = components

    def fit(self):
        c = Corpus(self.observations_)
        self.words_ = c.words
        self.model_ = mixture_words(c.X, c.allowed, c.w, shrink=self.shrink, reject=None,
                                    components=self.components, seed=self.seed)
        self._fit_thresholds(c)
        return self

    def _label(self, X):
        return self.model_.predict(np.asarray(X, dtype=float))[0]


# Hand-made CIELAB prototypes of the seven colour words (not learned; for the oracle).
COLOUR_PROTOTYPES = {
    "black": (15.0, 0.0, 0.0),
    "gray": (45.0, 0.0, 0.0),
    "white": (72.0, 0.0, 0.0),
    "red": (40.0, 55.0, 35.0),
    "green": (45.0, -40.0, 25.0),
    "blue": (35.0, 5.0, -40.0),
    "yellow": (60.0, -5.0, 62.0),
}


class PrototypeOracle(_Base):
    """Not a learner: the belief a person would write down by hand. Each training
    feature goes to the nearest hand-made prototype among the words said with it (if
    within ``radius`` ΔE); the same classifier and learned area shares as the learner
    then describe. It shows how far the features and tags allow any belief to go."""

    def __init__(
        self, radius: float = 25.0, prototypes=None, seed: int = 0, views: str = "pool",
        space=None, log_margin: bool = True,
    ) -> None:
        super().__init__(seed, views, log_margin)
        self.space = space
        self.radius = radius
        self.prototypes = dict(prototypes or COLOUR_PROTOTYPES)

    def fit(self):
        from .beliefs import BeliefProblem

        c = Corpus(self.observations_)
        self.words_ = c.words
        protos = np.array([self.prototypes[w] for w in c.words], dtype=float)
        if self.space is not None:  # the prototypes are CIELAB; the features may not be
            protos = self.space(protos)
        d = np.linalg.norm(c.X[:, None] - protos[None], axis=2)
        d[~c.allowed] = np.inf
        near = np.argmin(d, axis=1)
        a = np.where(d.min(axis=1) < self.radius, near, -1)
        prob = BeliefProblem(c, GaussianWords(min_share=0.01, reject=None,
                                              learn_thresholds=True, views=self.views,
                                              log_margin=self.log_margin),
                             proximity=20.0)
        a = prob.repair(a, np.random.default_rng(self.seed))
        _, self._fitted = prob.describe_all(a)
        return self

    def _label(self, X):
        return self._fitted.predict(np.asarray(X, dtype=float))[0]

    def describe(self, features, weights=None):
        x, w = check_features(features, weights)
        return _describe_with(self._fitted, self._label(x), w, self.words_)
