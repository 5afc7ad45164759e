"""The Bayesian classifier that turns a belief into descriptions (thesis §4.3.3.2).

Classes are words; the samples of a word are the features of its interpretation X(u).
Each word is a Gaussian with diagonal covariance (Gaussian naive Bayes; full with
``covariance="full"``) in the feature space (CIELAB for colours, where Euclidean
distance approximates perceived difference); variances have a floor so that a word
learned from one feature is not a needle.

How impertinent features are kept from producing words (the thesis is silent; spec §9):

- **reject option** (``reject``): a feature whose squared Mahalanobis distance to its
  best word exceeds the ``reject`` quantile of the chi-square law (d degrees of freedom)
  is *unnamed* — it resembles no word's examples (a brown patch on a "red" object);
- **area share** (``min_share``): a word is said about an observation only when the
  features it wins cover at least ``min_share`` of the observation's total weight (area),
  so a few pixels of shadow or print do not add "black".

With ``reject=None`` and ``min_share=0`` every feature names its most probable word, the
literal reading of the thesis.

**EM refinement** (:meth:`GaussianWords.fit_em`, :func:`mixture_words`; the default
learner's ``refine="em"``): the word Gaussians are re-estimated from *every* feature of
the tagged observations, each shared among the words said with it in proportion to its
posterior (expectation-maximisation, multiple-instance learning), starting from a belief.
A belief leaves out the features it does not assign, and a word learned from the few
features of one object is narrow; the refined words use every feature, and a ``ridge``
added to each covariance keeps them broad.

**Views** (``views``): a subject seen from several sides (the COIL objects are shown at
several turntable angles, and the tutor named what he saw in views 0°, 120°, 240°) has
per-view weights ``(n, g)``. ``"pool"`` adds the views up (one share per word over all
views); ``"majority"`` computes the share of each word in each view separately and says
the word when at least half of the views give it its threshold; ``"learned"`` learns per
word the fraction of views (any, a quarter, a third, half, two thirds, three quarters,
all) together with the threshold, the fraction nearest one half winning ties.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from ..errors import ParameterError

__all__ = ["GaussianWords", "KernelWords", "VIEW_FRACTIONS", "WordMixture", "mixture_words"]

# Candidate fractions of views for views="learned" (any view = 0.0 -> one view).
VIEW_FRACTIONS = (0.0, 0.25, 1 / 3, 0.5, 2 / 3, 0.75, 1.0)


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
    views : {"pool", "majority", "learned"}
        How the views of a subject are combined (module docstring).
    explain_away : bool
        Description by elimination (:meth:`explain_away_said`): a word whose features
        fall short of its threshold gives them to the next most probable word still in
        the running, the word furthest short first, until every word left either is said
        or holds nothing. Only with ``views="pool"``.
    log_margin : bool
        Learned thresholds sit at the geometric (not arithmetic) mean of the widest
        gap between the shares of observations with and without the word, and the
        widest gap is measured as a ratio.
    held_out_fallback : bool
        In :meth:`predict_held_out`, a word whose examples all come from the held-out
        observation keeps them (True) rather than being absent there.
    covariance : {"diag", "full"}
        Covariance of each word's Gaussian: diagonal (naive Bayes, thesis) or full, its
        eigenvalues floored at ``var_floor`` (the floor of the diagonal case, applied
        along the principal axes). A word whose examples lie along a line through
        several colour regions ("cool": greens and blues) is then an elongated ellipse
        instead of an axis-aligned box that also covers the region between them.
    ridge : float
        Added to every variance (every eigenvalue with a full covariance) before the
        floor, in feature units squared: shrinkage towards a broad isotropic Gaussian,
        so that a word's model does not shrink onto the few examples of one object
        (:meth:`fit_em`, the default learner's refinement, sets it from the data).
    """

    var_floor: float = 16.0
    reject: float | None = 0.999
    min_share: float = 0.05
    prior: str = "uniform"
    learn_thresholds: bool = False
    views: str = "pool"
    explain_away: bool = False
    log_margin: bool = False
    held_out_fallback: bool = True
    covariance: str = "diag"
    ridge: float = 0.0

    def __post_init__(self) -> None:
        if self.explain_away and self.views != "pool":
            raise ValueError("explain_away needs views='pool'")
        if self.covariance not in ("diag", "full"):
            raise ValueError(f"covariance must be 'diag' or 'full', got {self.covariance!r}")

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
        cov = None
        if self.covariance == "full":
            cov = np.empty((n_words, d, d))
            for i in range(d):
                for j in range(i, d):
                    m2 = np.bincount(lk, ws * xs[:, i] * xs[:, j], minlength=n_words) / safe
                    cov[:, i, j] = cov[:, j, i] = m2 - means[:, i] * means[:, j]
        return self._set_moments(means, var, cov, sw)

    def _set_moments(self, means: np.ndarray, var: np.ndarray, cov: np.ndarray | None,
                     sw: np.ndarray) -> GaussianWords:
        """Store each word's mean, (floored, ridged) variance or covariance and prior
        from its examples' weighted moments; ``sw`` (K,) is each word's example weight."""
        n_words, d = means.shape
        present = sw > 0
        self.means_ = means
        self.vars_ = np.maximum(var + self.ridge, self.var_floor)
        self.present_ = present
        self.n_words_ = n_words
        if self.covariance == "full":
            cov = cov.copy()
            cov[~present] = np.eye(d) * self.var_floor
            self._set_cov(cov)
        if self.prior == "weight":
            p = np.where(present, sw, 0.0)
            self.log_prior_ = np.log(np.maximum(p / max(p.sum(), 1e-300), 1e-300))
        else:
            self.log_prior_ = np.zeros(n_words)
        self._thr = None if self.reject is None else float(chi2.ppf(self.reject, d))
        return self

    def fit_soft(self, X: np.ndarray, resp: np.ndarray, w: np.ndarray | None = None):
        """Estimate each word's Gaussian from *soft* examples: feature i counts for word k
        with weight ``w[i] * resp[i, k]`` (``resp`` (N, K), rows summing to 1 or 0)."""
        X = np.asarray(X, dtype=float)
        r = np.asarray(resp, dtype=float)
        w = np.ones(len(X)) if w is None else np.asarray(w, dtype=float)
        rw = r * w[:, None]
        sw = rw.sum(axis=0)
        safe = np.where(sw > 0, sw, 1.0)
        means = (rw.T @ X) / safe[:, None]
        second = np.einsum("nk,ni,nj->kij", rw, X, X) / safe[:, None, None]
        cov = second - means[:, :, None] * means[:, None, :]
        var = np.maximum(np.einsum("kii->ki", cov), 0.0)
        return self._set_moments(means, var, cov if self.covariance == "full" else None, sw)

    def fit_em(
        self, X: np.ndarray, allowed: np.ndarray, w: np.ndarray | None = None,
        labels: np.ndarray | None = None, iters: int = 40, tol: float = 1e-6,
    ) -> GaussianWords:
        """Fit the word Gaussians by expectation-maximisation over *every* feature, each
        shared among the words it may name (multiple-instance learning).

        Parameters
        ----------
        X : (N, d) features; allowed : (N, K) bool, the words said with each feature
            (a row without any word takes no part); w : (N,) weights (area);
        labels : (N,) int, optional
            A starting belief: feature i belongs to word ``labels[i]`` (-1: to all its
            allowed words equally). None: every feature to its allowed words equally.
        iters : int
            At most this many E-M rounds; stops when no responsibility moves more than
            ``tol``.

        Returns
        -------
        self, with ``resp_`` (N, K) the final responsibilities and ``em_iters_``.
        """
        X, allowed, w, lab = _check_em_input(X, allowed, w, labels)
        n, k = allowed.shape
        if isinstance(iters, bool) or not isinstance(iters, (int, np.integer)) or iters < 1:
            raise ParameterError(f"iters must be an integer >= 1, got {iters!r}")
        resp = allowed / np.maximum(allowed.sum(axis=1, keepdims=True), 1)
        if lab is not None:
            held = np.flatnonzero(lab >= 0)
            resp[held] = 0.0
            resp[held, lab[held]] = 1.0
        done = 0
        for done in range(1, iters + 1):  # noqa: B007 - em_iters_ reports it
            self.fit_soft(X, resp, w)
            ll = self._scores(X)[0]
            ll[~allowed] = -np.inf
            top = ll.max(axis=1, keepdims=True)
            ok = np.isfinite(top[:, 0])
            new = np.zeros_like(resp)
            new[ok] = np.exp(ll[ok] - top[ok])
            new /= np.maximum(new.sum(axis=1, keepdims=True), 1e-300)
            moved = float(np.max(np.abs(new - resp))) if n else 0.0
            resp = new
            if moved < tol:
                break
        self.fit_soft(X, resp, w)
        self.resp_ = resp
        self.em_iters_ = done
        return self

    @staticmethod
    def _floored(cov: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(..., d, d) covariances with their eigenvalues floored at ``floor``: the
        floored covariances, their inverses and log-determinants."""
        ev, vec = np.linalg.eigh(cov)
        ev = np.maximum(ev, floor)
        vt = np.swapaxes(vec, -1, -2)
        return (vec * ev[..., None, :]) @ vt, (vec / ev[..., None, :]) @ vt, np.sum(
            np.log(ev), axis=-1)

    def _set_cov(self, cov: np.ndarray, ridge: bool = True) -> None:
        if ridge and self.ridge:
            cov = cov + self.ridge * np.eye(cov.shape[-1])
        self.covs_, self.precs_, self.logdets_ = self._floored(cov, self.var_floor)
        self.vars_ = np.einsum("kii->ki", self.covs_).copy()

    def _scores(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float)
        diff = X[:, None, :] - self.means_[None, :, :]
        if self.covariance == "full":
            maha = np.einsum("nki,kij,nkj->nk", diff, self.precs_, diff)
            loglik = -0.5 * (maha + self.logdets_[None]) + self.log_prior_
            loglik[:, ~self.present_] = -np.inf
            return loglik, maha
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

    def predict_held_out(
        self, X: np.ndarray, labels: np.ndarray, n_words: int, w: np.ndarray, obs: np.ndarray,
        return_loglik: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Word index of every feature by the classifier fitted *without its own
        observation* (leave-one-observation-out), in closed form.

        The word Gaussians are sums over features, so the parameters that observation q
        would get without its own examples are the totals minus q's contribution; each
        feature of q is then classified with them. A belief that claims an odd feature
        of one object for a word no longer explains that object by itself (the held-out
        fitness of :class:`~.beliefs.BeliefProblem`, ``score="held_out"``).

        Parameters
        ----------
        X : (N, d) features; labels : (N,) word index of each feature or -1 (the belief);
        n_words : int; w : (N,) weights; obs : (N,) observation index of each feature.

        Returns
        -------
        (N,) int: word index, or -1 when no word has examples outside the observation
        (or the reject option fires); with ``return_loglik`` also the (N, K) held-out
        log-likelihoods (-inf for words without examples outside the observation).
        """
        X = np.asarray(X, dtype=float)
        lab = np.asarray(labels)
        obs = np.asarray(obs, dtype=np.int64)
        w = np.asarray(w, dtype=float)
        n, d = X.shape
        q_n = int(obs.max()) + 1 if n else 0
        sel = lab >= 0
        idx = obs[sel] * n_words + lab[sel]
        m = q_n * n_words
        ws = w[sel]
        s0 = np.bincount(idx, ws, minlength=m).reshape(q_n, n_words)
        s1 = np.stack(
            [np.bincount(idx, ws * X[sel, j], minlength=m) for j in range(d)], axis=1
        ).reshape(q_n, n_words, d)
        full = self.covariance == "full"
        if full:  # second moments x_i x_j, (d, d) per word
            s2 = np.stack(
                [np.bincount(idx, ws * X[sel, i] * X[sel, j], minlength=m)
                 for i in range(d) for j in range(d)], axis=1,
            ).reshape(q_n, n_words, d, d)
        else:
            s2 = np.stack(
                [np.bincount(idx, ws * X[sel, j] ** 2, minlength=m) for j in range(d)], axis=1
            ).reshape(q_n, n_words, d)
        t0, t1, t2 = s0.sum(axis=0)[None], s1.sum(axis=0)[None], s2.sum(axis=0)[None]
        h0, h1, h2 = t0 - s0, t1 - s1, t2 - s2  # u's examples outside q
        if self.held_out_fallback:
            # a word all of whose examples come from q has nothing else to be learned
            # from: q keeps its own examples for it (else the word is never said there
            # and its threshold cannot be learned, e.g. every word after one exposure)
            own = (h0 <= 1e-12) & (t0 > 1e-12)
            h0 = np.where(own, t0, h0)
            h1 = np.where(own[:, :, None], t1, h1)
            h2 = np.where(own.reshape(own.shape + (1,) * (h2.ndim - 2)), t2, h2)
        present = h0 > 1e-12
        safe = np.where(present, h0, 1.0)[:, :, None]
        mean = h1 / safe
        if full:
            cov = h2 / safe[..., None] - mean[..., :, None] * mean[..., None, :]
            cov = cov + self.ridge * np.eye(d)
            cov[~present] = np.eye(d) * self.var_floor
            _, prec, logdet = self._floored(cov, self.var_floor)
        else:
            var = np.maximum(h2 / safe - mean * mean + self.ridge, self.var_floor)
        if self.prior == "weight":
            p = np.where(present, h0, 0.0)
            logp = np.log(np.maximum(p / np.maximum(p.sum(axis=1, keepdims=True), 1e-300),
                                     1e-300))
        else:
            logp = np.zeros((q_n, n_words))
        diff = X[:, None, :] - mean[obs]
        if full:
            maha = np.einsum("nki,nkij,nkj->nk", diff, prec[obs], diff)
            ll = -0.5 * (maha + logdet[obs]) + logp[obs]
        else:
            maha = np.sum(diff * diff / var[obs], axis=2)
            ll = -0.5 * (maha + np.sum(np.log(var), axis=2)[obs]) + logp[obs]
        ll[~present[obs]] = -np.inf
        best = np.argmax(ll, axis=1)
        out = np.where(np.isfinite(ll[np.arange(n), best]), best, -1)
        if self.reject is not None:
            thr = float(chi2.ppf(self.reject, d))
            out = np.where(maha[np.arange(n), best] > thr, -1, out)
        return (out, ll) if return_loglik else out

    def explain_away_said(
        self, loglik: np.ndarray, labels: np.ndarray, w: np.ndarray, obs: np.ndarray,
        n_obs: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Words said by elimination, and the final word of every feature.

        Every word starts in the running for every observation. Each round, features
        take their most probable word still in the running (features with
        ``labels < 0``, rejected, stay unnamed); a word holding part of an observation
        below its threshold is *failing*, and the failing word furthest below its
        threshold (largest threshold - share) leaves that observation's running. It
        stops when no observation has a failing word: every feature is then named by a
        word that is said. Why: a word that is rarely said (high threshold) otherwise
        keeps the features it wins, and the right word of a new object can fall
        below its own threshold (the yellow of a green-and-yellow box classified
        "black" because "black" was learned from one black-and-yellow box whose black
        print no segment shows).

        Parameters
        ----------
        loglik : (N, K) per-feature word log-likelihoods; labels : (N,) first-pass word
        of each feature (-1 = unnamed); w : (N,) weights; obs : (N,) observation index.

        Returns
        -------
        said : (n_obs, K) bool; labels : (N,) int
        """
        ll = np.asarray(loglik, dtype=float)
        k_n = ll.shape[1]
        t = getattr(self, "thresholds_", None)
        thr = np.full(k_n, self.min_share) if t is None else np.asarray(t, dtype=float)
        thr = np.maximum(thr, 1e-12)
        unnamed = np.asarray(labels) < 0
        alive = np.ones((n_obs, k_n), dtype=bool)
        rows = np.arange(len(ll))
        obs = np.asarray(obs, dtype=np.int64)
        w = np.asarray(w, dtype=float)
        tot = np.maximum(np.bincount(obs, w, minlength=n_obs), 1e-300)
        for _ in range(k_n + 1):
            llm = np.where(alive[obs], ll, -np.inf)
            lab = np.argmax(llm, axis=1)
            lab = np.where(unnamed | ~np.isfinite(llm[rows, lab]), -1, lab)
            ok = lab >= 0
            sh = np.bincount(obs[ok] * k_n + lab[ok], w[ok], minlength=n_obs * k_n).reshape(
                n_obs, k_n) / tot[:, None]
            fail = alive & (sh > 0) & (sh < thr[None, :])
            hit = fail.any(axis=1)
            if not hit.any():
                break
            worst = np.argmax(np.where(fail, thr[None, :] - sh, -np.inf), axis=1)
            alive[np.flatnonzero(hit), worst[hit]] = False
        return alive & (sh > 0) & (sh >= thr[None, :]), lab

    def shares(self, labels: np.ndarray, w: np.ndarray, obs: np.ndarray, n_obs: int) -> np.ndarray:
        """(n_obs, n_words) share of each observation's weight won by each word."""
        k = self.n_words_
        ok = labels >= 0
        flat = np.bincount(obs[ok] * k + labels[ok], w[ok], minlength=n_obs * k)
        tot = np.bincount(obs, w, minlength=n_obs)
        return flat.reshape(n_obs, k) / np.maximum(tot, 1e-300)[:, None]

    def view_shares(
        self, labels: np.ndarray, wv: np.ndarray, obs: np.ndarray, n_obs: int
    ) -> np.ndarray:
        """(n_obs, g, n_words) share of each view's weight won by each word; NaN for a
        view in which the observation has no weight (fewer views than others)."""
        k = self.n_words_
        wv = np.asarray(wv, dtype=float)
        if wv.ndim == 1:
            wv = wv[:, None]
        g = wv.shape[1]
        ok = labels >= 0
        idx = ((obs[ok] * k + labels[ok])[:, None] * g + np.arange(g)[None, :]).ravel()
        flat = np.bincount(idx, wv[ok].ravel(), minlength=n_obs * k * g)
        per = flat.reshape(n_obs, k, g).transpose(0, 2, 1)
        tidx = (obs[:, None] * g + np.arange(g)[None, :]).ravel()
        tot = np.bincount(tidx, wv.ravel(), minlength=n_obs * g).reshape(n_obs, g)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = per / tot[:, :, None]
        out[tot <= 0] = np.nan
        return out

    def describe_shares(
        self, labels: np.ndarray, wv: np.ndarray, obs: np.ndarray, n_obs: int
    ) -> np.ndarray:
        """What :meth:`said` and :meth:`fit_thresholds` read: pooled shares (n_obs, K)
        with ``views="pool"``, else per-view shares (n_obs, g, K)."""
        wv = np.asarray(wv, dtype=float)
        if self.views == "pool":
            w = wv.sum(axis=1) if wv.ndim == 2 else wv
            return self.shares(labels, w, obs, n_obs)
        return self.view_shares(labels, wv, obs, n_obs)

    @staticmethod
    def view_statistic(v3: np.ndarray, fraction: float | np.ndarray) -> np.ndarray:
        """(Q, K): the share that at least ``fraction`` of each observation's views reach
        (the r-th largest per-view share, r = max(1, ceil(fraction x views))); a
        fraction per word may be given as a (K,) array."""
        q_n, g, k_n = v3.shape
        srt = -np.sort(-np.where(np.isnan(v3), -np.inf, v3), axis=1)  # descending
        n_v = np.maximum((~np.isnan(v3[:, :, 0])).sum(axis=1), 1)  # (Q,)
        f = np.broadcast_to(np.asarray(fraction, dtype=float), (k_n,))
        r = np.maximum(np.ceil(f[None, :] * n_v[:, None] - 1e-9).astype(np.int64), 1) - 1
        out = np.take_along_axis(srt, r[:, None, :], axis=1)[:, 0, :]
        return np.where(np.isfinite(out), out, 0.0)

    def _best_threshold(self, s: np.ndarray, y: np.ndarray) -> tuple[float, int]:
        """The threshold t making "say iff s >= t" agree best with y, and its errors:
        half-way between consecutive observed values, the widest gap among ties, never
        below ``min_share``."""
        t0 = max(self.min_share, 1e-12)
        v = np.unique(np.concatenate([[0.0], s, [1.0]]))
        if v.size < 2:
            return t0, int(np.sum(y != (s >= t0)))
        if self.log_margin:
            # shares are proportions: the margin between 2 % and 30 % is a ratio, so
            # the threshold sits at the geometric mean of the gap's ends
            lo = np.maximum(v[:-1], max(self.min_share, 1e-3))
            cand = np.sqrt(lo * v[1:])
            gap = np.log(v[1:] / lo)
        else:
            cand = 0.5 * (v[:-1] + v[1:])
            gap = v[1:] - v[:-1]
        keep = cand >= self.min_share
        if not keep.any():
            return t0, int(np.sum(y != (s >= t0)))
        cand, gap = cand[keep], gap[keep]
        # errors(t) = #(y and s < t) + #(not y and s >= t)
        miss = np.searchsorted(np.sort(s[y]), cand, side="left")
        fa = (~y).sum() - np.searchsorted(np.sort(s[~y]), cand, side="left")
        err = miss + fa
        best = np.flatnonzero(err == err.min())
        return float(cand[best[np.argmax(gap[best])]]), int(err.min())

    def fit_thresholds(self, shares: np.ndarray, truth: np.ndarray) -> np.ndarray:
        """Learn one share threshold per word from described observations.

        For word k, the threshold t_k that makes "say k iff share >= t_k" agree best with
        the tutor's words ``truth`` (Q, K) on these observations; thresholds are taken
        half-way between consecutive observed shares, and among equally good ones the
        one in the widest gap (largest margin). Never below ``min_share``. Stored in
        ``thresholds_`` and used by :meth:`said`.

        ``shares`` (Q, g, K) are per-view shares (``views`` other than ``"pool"``): the
        statistic thresholded is then the share reached by half of the views
        (``"majority"``) or, for ``"learned"``, by the fraction of views in
        :data:`VIEW_FRACTIONS` with the fewest errors (nearest one half among ties),
        stored in ``fractions_``.
        """
        truth = np.asarray(truth, dtype=bool)
        if shares.ndim == 2:
            k_n = shares.shape[1]
            thr = np.array(
                [self._best_threshold(shares[:, k], truth[:, k])[0] for k in range(k_n)]
            )
            self.thresholds_ = thr
            self.fractions_ = None
            return thr
        k_n = shares.shape[2]
        fracs = VIEW_FRACTIONS if self.views == "learned" else (0.5,)
        best_err = np.full(k_n, np.inf)
        best_gap = np.full(k_n, np.inf)
        thr = np.full(k_n, max(self.min_share, 1e-12))
        frac = np.full(k_n, 0.5)
        for f in fracs:
            st = self.view_statistic(shares, f)
            for k in range(k_n):
                t, e = self._best_threshold(st[:, k], truth[:, k])
                gap = abs(f - 0.5)
                if e < best_err[k] or (e == best_err[k] and gap < best_gap[k]):
                    best_err[k], best_gap[k], thr[k], frac[k] = e, gap, t, f
        self.thresholds_ = thr
        self.fractions_ = frac
        return thr

    def said(self, shares: np.ndarray) -> np.ndarray:
        """Which words are said: share > 0 and >= the word's threshold (``min_share``, or
        the learned ``thresholds_``). Per-view shares (Q, g, K) are first reduced to the
        share reached by the word's fraction of views (one half unless learned)."""
        if shares.ndim == 3:
            f = getattr(self, "fractions_", None)
            shares = self.view_statistic(shares, 0.5 if f is None else f)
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
            "views": self.views,
            "explain_away": self.explain_away,
            "log_margin": self.log_margin,
            "held_out_fallback": self.held_out_fallback,
            "covariance": self.covariance,
            "ridge": self.ridge,
            "covs": self.covs_.tolist() if self.covariance == "full" else None,
            "fractions": None
            if getattr(self, "fractions_", None) is None
            else [float(f) for f in self.fractions_],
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
        c = cls(d["var_floor"], d["reject"], d["min_share"], d["prior"], d.get("learn", False),
                d.get("views", "pool"), d.get("explain_away", False),
                d.get("log_margin", False), d.get("held_out_fallback", True),
                d.get("covariance", "diag"), d.get("ridge", 0.0))
        c.means_ = np.array(d["means"], dtype=float).reshape(len(d["present"]), -1)
        c.vars_ = np.array(d["vars"], dtype=float).reshape(c.means_.shape)
        if c.covariance == "full":
            k, dim = c.means_.shape
            # the saved covariances are already ridged and floored: keep them as saved
            # (a second eigendecomposition would move their last bits)
            covs = np.array(d["covs"], dtype=float).reshape(k, dim, dim)
            c._set_cov(covs, ridge=False)
            c.covs_ = covs
            c.vars_ = np.array(d["vars"], dtype=float).reshape(c.means_.shape)
        c.present_ = np.array(d["present"], dtype=bool)
        c.log_prior_ = np.array(d["log_prior"], dtype=float)
        c.n_words_ = len(c.present_)
        t = d.get("thresholds")
        if t is not None:
            c.thresholds_ = np.array([np.inf if v is None else v for v in t], dtype=float)
        f = d.get("fractions")
        c.fractions_ = None if f is None else np.array(f, dtype=float)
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

    def predict_held_out(self, X, labels, n_words, w, obs, return_loglik=False):
        """Leave-one-observation-out prediction (as
        :meth:`GaussianWords.predict_held_out`): each feature is scored by the kernels
        of the examples of *other* observations (its own when a word has no other);
        no reject option or prior in this pass."""
        X = np.asarray(X, dtype=float)
        lab = np.asarray(labels)
        obs = np.asarray(obs, dtype=np.int64)
        w = np.asarray(w, dtype=float)
        n = len(X)
        sel = np.flatnonzero(lab >= 0)
        ll = np.full((n, n_words), -np.inf)
        if sel.size:
            s = X[sel]
            d2 = (np.sum(X * X, axis=1)[:, None] + np.sum(s * s, axis=1)[None, :]
                  - 2.0 * X @ s.T)
            d2 = np.maximum(d2, 0.0) / self.bandwidth**2
            other = obs[:, None] != obs[sel][None, :]
            m = d2.min(axis=1, keepdims=True)
            kern = np.exp(-0.5 * (d2 - m))
            onehot = np.zeros((sel.size, n_words))
            onehot[np.arange(sel.size), lab[sel]] = w[sel]
            w_out = other.astype(float) @ onehot  # (N, K) example weight outside q
            dens_out = (kern * other) @ onehot
            if self.held_out_fallback:
                w_all = np.broadcast_to(onehot.sum(axis=0), w_out.shape)
                own = (w_out <= 1e-12) & (w_all > 1e-12)
                dens_out = np.where(own, kern @ onehot, dens_out)
                w_out = np.where(own, w_all, w_out)
            with np.errstate(divide="ignore", invalid="ignore"):
                ll = np.log(dens_out / np.where(w_out > 0, w_out, 1.0)) - 0.5 * m
            ll[w_out <= 1e-12] = -np.inf
        best = np.argmax(ll, axis=1)
        out = np.where(np.isfinite(ll[np.arange(n), best]), best, -1)
        return (out, ll) if return_loglik else out

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update(kind="kernel", bandwidth=self.bandwidth, samples=self.samples_.tolist(),
                 sample_labels=self.sample_labels_.tolist(), sample_w=self.sample_w_.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict) -> KernelWords:
        g = GaussianWords.from_dict(d)
        c = cls(g.var_floor, g.reject, g.min_share, g.prior, g.learn_thresholds, g.views,
                g.explain_away, g.log_margin, g.held_out_fallback, bandwidth=d["bandwidth"])
        c.__dict__.update({k: v for k, v in g.__dict__.items() if k.endswith("_") or k == "_thr"})
        dim = c.means_.shape[1]
        c.samples_ = np.array(d["samples"], dtype=float).reshape(-1, dim)
        c.sample_labels_ = np.array(d["sample_labels"], dtype=np.int64)
        c.sample_w_ = np.array(d["sample_w"], dtype=float)
        return c


def _check_em_input(X, allowed, w, labels):
    """The inputs of :meth:`GaussianWords.fit_em` as arrays, or a ParameterError naming
    what is wrong with them."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or not np.all(np.isfinite(X)):
        raise ParameterError(f"features must be a finite (N, d) array, got shape {X.shape}")
    allowed = np.asarray(allowed)
    if allowed.ndim != 2 or allowed.shape[0] != len(X) or allowed.dtype != bool:
        raise ParameterError(
            f"allowed must be a boolean (N, K) array with N = {len(X)} features, got "
            f"{allowed.dtype} of shape {allowed.shape}")
    w = np.ones(len(X)) if w is None else np.asarray(w, dtype=float)
    if w.shape != (len(X),) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ParameterError(f"weights must be {len(X)} finite values >= 0, got shape "
                             f"{w.shape}")
    lab = None
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (len(X),) or not np.issubdtype(lab.dtype, np.integer):
            raise ParameterError(f"labels must be {len(X)} integers, got {lab.dtype} of "
                                 f"shape {lab.shape}")
        held = lab >= 0
        if np.any(lab[held] >= allowed.shape[1]) or not np.all(
                allowed[np.flatnonzero(held), lab[held]]):
            raise ParameterError("labels must give each feature -1 or one of the words "
                                 "said with it")
    return X, allowed, w, lab


def mixture_words(
    X: np.ndarray, allowed: np.ndarray, w: np.ndarray, labels: np.ndarray | None = None,
    *, shrink: float = 0.2, iters: int = 40, components: int | str = 1, seed: int = 0,
    **params,
) -> GaussianWords:
    """Word Gaussians fitted by EM over every feature (:meth:`GaussianWords.fit_em`):
    full covariances, priors by weight, and a ridge of ``shrink`` times the mean
    variance of the features that may name a word (scale-free: about 100 ΔE² for the
    COIL colour features). ``labels`` is the starting belief (None: a uniform start);
    ``params`` are the other :class:`GaussianWords` parameters (thresholds, views ...).

    ``components``: Gaussians per word. 1 (default): one each. An integer C > 1, or
    ``"bic"`` (C from 1 to :data:`MAX_COMPONENTS` chosen per word by the Bayesian
    information criterion): after the one-Gaussian EM, the features each word wins are
    split by a Gaussian mixture (``seed``), and EM runs again over the components, each
    feature shared among the components of the words said with it; returns a
    :class:`WordMixture`. A word whose examples form separate clusters
    ("warm": reds and yellows) is then several Gaussians instead of one broad one.
    """
    if not isinstance(shrink, (int, float)) or isinstance(shrink, bool) or not shrink >= 0:
        raise ParameterError(f"shrink must be a number >= 0, got {shrink!r}")
    check_components(components)
    X, allowed, w, labels = _check_em_input(X, allowed, w, labels)
    some = allowed.any(axis=1)
    xt, wt = X[some], w[some]
    scale = 0.0
    if wt.sum() > 0:
        mean = (wt[:, None] * xt).sum(axis=0) / wt.sum()
        scale = float(np.mean((wt[:, None] * (xt - mean) ** 2).sum(axis=0) / wt.sum()))
    kw = {**params, "prior": "weight", "covariance": "full", "ridge": shrink * scale}
    clf = GaussianWords(**kw).fit_em(X, allowed, w, labels=labels, iters=iters)
    if components == 1:
        return clf
    owner, start = _split_words(X, some, clf.resp_, components, shrink * scale, seed)
    parts = GaussianWords(**kw).fit_em(X, allowed[:, owner], w, labels=start, iters=iters)
    return WordMixture(**kw).set_components(parts, owner, allowed.shape[1])


#: Most Gaussians per word that ``components="bic"`` considers.
MAX_COMPONENTS = 3
# a word is split into C Gaussians only if it wins at least this many features per Gaussian
_FEATURES_PER_COMPONENT = 5


def check_components(components) -> None:
    """ParameterError unless ``components`` is an integer >= 1 or ``"bic"``."""
    ok = components == "bic" if isinstance(components, str) else (
        isinstance(components, (int, np.integer)) and not isinstance(components, bool)
        and components >= 1)
    if not ok:
        raise ParameterError(f"components must be an integer >= 1 or 'bic', got "
                             f"{components!r}")


def _split_words(X, some, resp, components, reg, seed):
    """Each word's features (those it wins, ``resp`` (N, K)) split into Gaussians: the
    word of each component (M,) and a starting component per feature (N,), -1 for the
    features that name no word."""
    from sklearn.mixture import GaussianMixture

    word = np.argmax(resp, axis=1)
    start = np.full(len(X), -1, dtype=np.int64)
    owner: list[int] = []
    tries = range(1, MAX_COMPONENTS + 1) if components == "bic" else [components]
    for k in range(resp.shape[1]):
        sel = np.flatnonzero(some & (word == k))
        fits = []
        for c in tries:
            if len(sel) < (2 if c == 1 else _FEATURES_PER_COMPONENT * c):
                break
            gm = GaussianMixture(c, covariance_type="full", reg_covar=max(reg, 1e-6),
                                 random_state=seed, n_init=1 if c == 1 else 2).fit(X[sel])
            fits.append((gm.bic(X[sel]), c, gm))
        n_c, part = 1, np.zeros(len(sel), dtype=np.int64)
        if fits:
            _, n_c, gm = min(fits, key=lambda t: t[0])
            if n_c > 1:
                part = gm.predict(X[sel])
        start[sel] = len(owner) + part
        owner.extend([k] * n_c)
    return np.array(owner, dtype=np.int64), start


@dataclass
class WordMixture(GaussianWords):
    """Words as mixtures of Gaussians (:func:`mixture_words` with ``components`` > 1).

    ``components_`` is a :class:`GaussianWords` over the components and ``owner_`` (M,)
    the word of each; a feature's log-likelihood for a word is the log-sum over the word's
    components (their priors included), its Mahalanobis distance the least over them. The
    word-level ``means_`` / ``vars_`` are the mixture's moments (for
    :meth:`~.learner.WordLearner.meaning`); the description rule (shares, thresholds)
    works on words as in :class:`GaussianWords`.
    """

    def set_components(self, parts: GaussianWords, owner: np.ndarray, n_words: int
                       ) -> WordMixture:
        self.components_ = parts
        self.owner_ = np.asarray(owner, dtype=np.int64)
        k, d = n_words, parts.means_.shape[1]
        pi = np.where(parts.present_, np.exp(parts.log_prior_), 0.0)
        self.present_ = np.bincount(self.owner_, parts.present_, minlength=k) > 0
        pw = np.bincount(self.owner_, pi, minlength=k)
        self.log_prior_ = np.log(np.maximum(pw, 1e-300))
        safe = np.where(pw > 0, pw, 1.0)
        self.means_ = np.zeros((k, d))
        np.add.at(self.means_, self.owner_, pi[:, None] * parts.means_)
        self.means_ /= safe[:, None]
        second = parts.vars_ + parts.means_**2
        m2 = np.zeros((k, d))
        np.add.at(m2, self.owner_, pi[:, None] * second)
        self.vars_ = np.maximum(m2 / safe[:, None] - self.means_**2, self.var_floor)
        self.covs_ = self.vars_[:, :, None] * np.eye(d)  # the moments, as saved
        self.n_words_ = k
        self._thr = parts._thr
        return self

    def _scores(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cl, cm = self.components_._scores(X)
        n, k = len(cl), self.n_words_
        loglik = np.full((n, k), -np.inf)
        maha = np.full((n, k), np.inf)
        for j in range(k):
            cols = self.owner_ == j
            if cols.any() and self.present_[j]:
                top = cl[:, cols].max(axis=1, keepdims=True)
                fin = np.isfinite(top[:, 0])
                loglik[fin, j] = top[fin, 0] + np.log(
                    np.exp(cl[fin][:, cols] - top[fin]).sum(axis=1))
                maha[:, j] = cm[:, cols].min(axis=1)
        return loglik, maha

    def fit(self, *args, **kw):
        raise NotImplementedError("fit a WordMixture with mixture_words(components=...)")

    fit_soft = fit_em = fit

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update(kind="mixture", components=self.components_.to_dict(),
                 owner=self.owner_.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict) -> WordMixture:
        g = GaussianWords.from_dict({**d, "covariance": "diag", "covs": None})
        c = cls(g.var_floor, g.reject, g.min_share, g.prior, g.learn_thresholds, g.views,
                g.explain_away, g.log_margin, g.held_out_fallback, d.get("covariance", "full"),
                g.ridge)
        c.set_components(GaussianWords.from_dict(d["components"]),
                         np.array(d["owner"], dtype=np.int64), len(d["present"]))
        for k in ("thresholds_", "fractions_"):
            if hasattr(g, k):
                setattr(c, k, getattr(g, k))
        return c


def classifier_from_dict(d: dict) -> GaussianWords:
    """Rebuild a saved classifier of any kind."""
    kinds = {"kernel": KernelWords, "mixture": WordMixture}
    return kinds.get(d.get("kind"), GaussianWords).from_dict(d)
