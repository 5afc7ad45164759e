"""The Bayesian classifier that turns a belief into descriptions (thesis §4.3.3.2).

Classes are words; the samples of a word are the features of its interpretation X(u).
Each word is a Gaussian with diagonal covariance (Gaussian naive Bayes) in the feature
space (CIELAB for colours, where Euclidean distance approximates perceived difference);
variances have a floor so that a word learned from one feature is not a needle.

How impertinent features are kept from producing words (the thesis is silent; spec §9):

- **reject option** (``reject``): a feature whose squared Mahalanobis distance to its
  best word exceeds the ``reject`` quantile of the chi-square law (d degrees of freedom)
  is *unnamed* — it resembles no word's examples (a brown patch on a "red" object);
- **area share** (``min_share``): a word is said about an observation only when the
  features it wins cover at least ``min_share`` of the observation's total weight (area),
  so a few pixels of shadow or print do not add "black".

With ``reject=None`` and ``min_share=0`` every feature names its most probable word, the
literal reading of the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

__all__ = ["GaussianWords"]


@dataclass
class GaussianWords:
    """Gaussian naive Bayes over words, with a reject option and an area-share rule.

    Parameters
    ----------
    var_floor : float
        Smallest variance per dimension (feature units squared).
    reject : float or None
        Chi-square quantile in (0, 1) beyond which a feature is unnamed; None = never.
    min_share : float
        Share of an observation's weight a word must win to be said, in [0, 1).
    prior : {"uniform", "weight"}
        Class priors: equal, or proportional to the weight of each word's examples.
    learn_thresholds : bool
        Learn a share threshold per word (:meth:`fit_thresholds`) from the observations
        the belief is scored on (default config); else ``min_share`` for every word.
    """

    var_floor: float = 16.0
    reject: float | None = 0.999
    min_share: float = 0.05
    prior: str = "uniform"
    learn_thresholds: bool = False

    def fit(self, X: np.ndarray, labels: np.ndarray, n_words: int, w: np.ndarray | None = None):
        """Estimate each word's mean and variance from the features labelled with it.

        ``labels[i]`` is the word index of feature i or -1 (not an example of any word).
        Words without examples get ``present_[k] = False`` and are never predicted.
        """
        X = np.asarray(X, dtype=float)
        d = X.shape[1]
        lab = np.asarray(labels)
        w = np.ones(len(X)) if w is None else np.asarray(w, dtype=float)
        sel = lab >= 0
        lk = lab[sel]
        ws = w[sel]
        xs = X[sel]
        sw = np.bincount(lk, ws, minlength=n_words)
        present = sw > 0
        safe = np.where(present, sw, 1.0)
        means = np.empty((n_words, d))
        var = np.empty((n_words, d))
        for j in range(d):
            m = np.bincount(lk, ws * xs[:, j], minlength=n_words) / safe
            m2 = np.bincount(lk, ws * xs[:, j] ** 2, minlength=n_words) / safe
            means[:, j] = m
            var[:, j] = np.maximum(m2 - m * m, 0.0)
        self.means_ = means
        self.vars_ = np.maximum(var, self.var_floor)
        self.present_ = present
        self.n_words_ = n_words
        if self.prior == "weight":
            p = np.where(present, sw, 0.0)
            self.log_prior_ = np.log(np.maximum(p / max(p.sum(), 1e-300), 1e-300))
        else:
            self.log_prior_ = np.zeros(n_words)
        self._thr = None if self.reject is None else float(chi2.ppf(self.reject, d))
        return self

    def _scores(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float)
        diff = X[:, None, :] - self.means_[None, :, :]
        maha = np.sum(diff * diff / self.vars_[None], axis=2)
        loglik = -0.5 * (maha + np.sum(np.log(self.vars_), axis=1)[None]) + self.log_prior_
        loglik[:, ~self.present_] = -np.inf
        return loglik, maha

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Word index per feature (-1 when rejected or no word has examples) and its
        posterior probability."""
        if not self.present_.any():
            return np.full(len(X), -1), np.zeros(len(X))
        loglik, maha = self._scores(X)
        best = np.argmax(loglik, axis=1)
        top = loglik[np.arange(len(X)), best]
        post = 1.0 / np.sum(np.exp(loglik - top[:, None]), axis=1)
        if self._thr is not None:
            rej = maha[np.arange(len(X)), best] > self._thr
            best = np.where(rej, -1, best)
        return best, post

    def shares(self, labels: np.ndarray, w: np.ndarray, obs: np.ndarray, n_obs: int) -> np.ndarray:
        """(n_obs, n_words) share of each observation's weight won by each word."""
        k = self.n_words_
        ok = labels >= 0
        flat = np.bincount(obs[ok] * k + labels[ok], w[ok], minlength=n_obs * k)
        tot = np.bincount(obs, w, minlength=n_obs)
        return flat.reshape(n_obs, k) / np.maximum(tot, 1e-300)[:, None]

    def fit_thresholds(self, shares: np.ndarray, truth: np.ndarray) -> np.ndarray:
        """Learn one share threshold per word from described observations.

        For word k, the threshold t_k that makes "say k iff share >= t_k" agree best with
        the tutor's words ``truth`` (Q, K) on these observations; thresholds are taken
        half-way between consecutive observed shares, and among equally good ones the
        one in the widest gap (largest margin). Never below ``min_share``. Stored in
        ``thresholds_`` and used by :meth:`said`.
        """
        q_n, k_n = shares.shape
        thr = np.full(k_n, max(self.min_share, 1e-12))
        for k in range(k_n):
            s = shares[:, k]
            y = truth[:, k]
            v = np.unique(np.concatenate([[0.0], s, [1.0]]))
            if v.size < 2:
                continue
            cand = 0.5 * (v[:-1] + v[1:])
            gap = v[1:] - v[:-1]
            keep = cand >= self.min_share
            if not keep.any():
                continue
            cand, gap = cand[keep], gap[keep]
            # errors(t) = #(y and s < t) + #(not y and s >= t)
            miss = np.searchsorted(np.sort(s[y]), cand, side="left")
            fa = (~y).sum() - np.searchsorted(np.sort(s[~y]), cand, side="left")
            err = miss + fa
            best = np.flatnonzero(err == err.min())
            thr[k] = cand[best[np.argmax(gap[best])]]
        self.thresholds_ = thr
        return thr

    def said(self, shares: np.ndarray) -> np.ndarray:
        """Which words are said: share > 0 and >= the word's threshold (``min_share``, or
        the learned ``thresholds_``)."""
        t = getattr(self, "thresholds_", None)
        if t is None:
            return (shares > 0) & (shares >= self.min_share)
        return (shares > 0) & (shares >= t[None, :])

    def to_dict(self) -> dict:
        return {
            "var_floor": self.var_floor,
            "reject": self.reject,
            "min_share": self.min_share,
            "prior": self.prior,
            "learn": self.learn_thresholds,
            "means": self.means_.tolist(),
            "vars": self.vars_.tolist(),
            "present": self.present_.tolist(),
            "log_prior": self.log_prior_.tolist(),
            "thresholds": None
            if getattr(self, "thresholds_", None) is None
            else [float(t) if np.isfinite(t) else None for t in self.thresholds_],
        }

    @classmethod
    def from_dict(cls, d: dict) -> GaussianWords:
        c = cls(d["var_floor"], d["reject"], d["min_share"], d["prior"], d.get("learn", False))
        c.means_ = np.array(d["means"], dtype=float).reshape(len(d["present"]), -1)
        c.vars_ = np.array(d["vars"], dtype=float).reshape(c.means_.shape)
        c.present_ = np.array(d["present"], dtype=bool)
        c.log_prior_ = np.array(d["log_prior"], dtype=float)
        c.n_words_ = len(c.present_)
        t = d.get("thresholds")
        if t is not None:
            c.thresholds_ = np.array([np.inf if v is None else v for v in t], dtype=float)
        dim = c.means_.shape[1]
        c._thr = None if c.reject is None else float(chi2.ppf(c.reject, dim))
        return c


@dataclass
class KernelWords(GaussianWords):
    """Bayes with a kernel (Parzen) density per word instead of one Gaussian.

    ``p(x | u)`` is the weight-averaged isotropic Gaussian kernel of width ``bandwidth``
    around the features of X(u), so a word whose examples form several clusters
    ("warm": reds and yellows) is modelled as such. The reject option compares the
    squared distance to the nearest example of the winning word, in bandwidths, with the
    chi-square quantile. ``means_`` / ``vars_`` are still estimated (for
    :meth:`~.learner.WordLearner.meaning`).
    """

    bandwidth: float = 6.0

    def fit(self, X, labels, n_words, w=None):
        super().fit(X, labels, n_words, w)
        X = np.asarray(X, dtype=float)
        lab = np.asarray(labels)
        w = np.ones(len(X)) if w is None else np.asarray(w, dtype=float)
        sel = lab >= 0
        self.samples_ = X[sel]
        self.sample_labels_ = lab[sel].astype(np.int64)
        self.sample_w_ = w[sel]
        return self

    def _scores(self, X):
        X = np.asarray(X, dtype=float)
        n, k = len(X), self.n_words_
        if self.samples_.shape[0] == 0:
            return np.full((n, k), -np.inf), np.full((n, k), np.inf)
        h2 = self.bandwidth**2
        s = self.samples_
        d2 = (np.sum(X * X, axis=1)[:, None] + np.sum(s * s, axis=1)[None, :]
              - 2.0 * X @ s.T)
        d2 = np.maximum(d2, 0.0) / h2
        onehot = np.zeros((len(s), k))
        onehot[np.arange(len(s)), self.sample_labels_] = self.sample_w_
        sw = np.maximum(onehot.sum(axis=0), 1e-300)
        # log-sum-exp per word, stabilised by the nearest sample overall
        m = d2.min(axis=1, keepdims=True)
        dens = (np.exp(-0.5 * (d2 - m)) @ onehot) / sw
        with np.errstate(divide="ignore"):
            loglik = np.log(dens) - 0.5 * m + self.log_prior_
        loglik[:, ~self.present_] = -np.inf
        nearest = np.full((n, k), np.inf)
        for j in range(k):
            cols = self.sample_labels_ == j
            if cols.any():
                nearest[:, j] = d2[:, cols].min(axis=1)
        return loglik, nearest

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update(kind="kernel", bandwidth=self.bandwidth, samples=self.samples_.tolist(),
                 sample_labels=self.sample_labels_.tolist(), sample_w=self.sample_w_.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict) -> KernelWords:
        g = GaussianWords.from_dict(d)
        c = cls(g.var_floor, g.reject, g.min_share, g.prior, g.learn_thresholds,
                d["bandwidth"])
        c.__dict__.update({k: v for k, v in g.__dict__.items() if k.endswith("_") or k == "_thr"})
        dim = c.means_.shape[1]
        c.samples_ = np.array(d["samples"], dtype=float).reshape(-1, dim)
        c.sample_labels_ = np.array(d["sample_labels"], dtype=np.int64)
        c.sample_w_ = np.array(d["sample_w"], dtype=float)
        return c


def classifier_from_dict(d: dict) -> GaussianWords:
    """Rebuild a saved classifier of either kind."""
    return KernelWords.from_dict(d) if d.get("kind") == "kernel" else GaussianWords.from_dict(d)
