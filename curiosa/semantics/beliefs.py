"""Coherent belief generation and belief evolution (thesis §4.3.2–4.3.3, Appendix C).

A genome is an *assignment* (see :mod:`curiosa.semantics.core`): the word index claiming
each feature, or -1. Representing a belief this way makes the invariant of Eq. 25 (no
feature in two interpretations) hold by construction; :class:`~.core.Belief` checks it
again whenever a belief is materialised.

- :meth:`BeliefProblem.random_genome` is Algorithm 5: utterances in random order; the
  first feature of X(u) is, among the unassigned features observed with u, the one
  farthest from every feature already assigned; then u repeatedly takes the remaining
  feature observed with it that is nearest to X(u), keeping it with probability
  ``1 - dst`` where dst is its mean distance to X(u) normalised to 0..1 (proximity); a
  feature looked at is removed from the pool whether kept or not. Finally *coherence*:
  every observation where u was said keeps at least one of its features in X(u)
  (:meth:`BeliefProblem.repair`).
- Normalisation of dst: ``proximity=None`` (thesis) divides by the largest distance
  between any two features; a number divides by that fixed scale and clips at 1 (default
  config: features farther than ``proximity`` from X(u) never join it).
- Fitness (§4.3.3.2): train :class:`~.classifier.GaussianWords` on the belief, describe
  every observation, ``v_q = |U_m ∪ U_Bq| - |U_m ∩ U_Bq|`` (Eq. 26), fitness = mean over
  observations of ``1 / (1 + v_q)``. Default config (``score="held_out"``): each
  observation is described by the classifier fitted without its own features.
- Crossover (§4.3.3.4): one point over the ordered list of interpretations; a feature
  claimed by both parents' halves goes to one of the two words at random (repair), then
  coherence is restored.
- Mutation (§4.3.3.5): X(u) is rebuilt from ``I_aux`` (features seen with u and held by no
  other interpretation): a random member seeds it, the others join by proximity as in
  Algorithm 5. Strength s mutates ``round(s)`` words.
- Mute words (default config, ``support`` / ``useful``): a word the belief does not say
  rightly on enough scored observations, or whose won area lies mostly where it is not
  said, is dropped from the description (its features go to the next most probable
  word) and from the fitted classifier.
"""

from __future__ import annotations

import copy

import numpy as np

from ..evolution import Problem
from . import _kernels
from .classifier import GaussianWords
from .core import Corpus

__all__ = ["BeliefProblem", "pairwise_distances"]


def pairwise_distances(X: np.ndarray) -> np.ndarray:
    """Euclidean distance matrix (float32)."""
    X = np.asarray(X, dtype=np.float64)
    sq = np.sum(X * X, axis=1)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * X @ X.T, 0.0)
    return np.sqrt(d2).astype(np.float32)


class BeliefProblem(Problem[np.ndarray]):
    """Beliefs about a :class:`~.core.Corpus` as a problem for :func:`~curiosa.evolution.evolve`.

    Parameters
    ----------
    corpus : Corpus
    classifier : GaussianWords
        Template of the fitness classifier (its parameters are used, it is refitted).
    proximity : float or None
        Distance normalisation of the proximity rule (None = largest pairwise distance).
    seed_weighted : bool
        Default config: the first feature of X(u) in Algorithm 5 and the seed of a
        mutation are drawn among the candidates with probability proportional to
        weight x specificity^spec_power (:meth:`_specificity`) instead of the farthest
        feature (thesis) or a uniform draw.
    spec_power : float
        Sharpness of the specificity weighting.
    shared_pool : bool
        True (thesis): a feature looked at by one word and rejected leaves the pool of
        every word; False: each word has its own pool.
    score : {"train", "held_out"}
        How a belief is scored. ``"train"`` (thesis, §4.3.3.2): the classifier fitted
        on the belief describes the observations it was fitted on. ``"held_out"``:
        every observation is described by the classifier fitted without its own
        features (:meth:`~.classifier.GaussianWords.predict_held_out`), and the share
        thresholds are learned from those descriptions, so a belief is rewarded for
        meanings that carry over to other objects, not for claiming an odd feature
        that explains one object alone.
    consistency : float
        Weight λ in [0, 1) of the consistency term of the fitness (0 = thesis):
        fitness = (1 - λ) · mean 1/(1 + v_q) + λ · mean over observations of the share
        of the observation's area classified as words the tutor said there. Without
        it, a rarely said word (a "black" learned from the yellow features of one
        black-and-yellow object) can claim features that its high share threshold
        never lets it name, and then steals them from the right word on new objects;
        the term makes every such stolen feature cost fitness.
    support : int
        A word must be said rightly (with the tutor) on at least ``support`` of the
        scored observations for its interpretation to name anything (0 = thesis: every
        word names the features it wins). A word below it is *mute*: its features go to
        the next most probable word and the fitted classifier never predicts it
        (``muted_``). Why: a word tagged on one or two objects whose colour no segment
        shows on its own (the black print of obj79 merged into its yellow) gets an
        interpretation made of another colour; its learned share threshold is then so
        high that it is never said, but it still wins those features on new objects and
        pushes the right word ("yellow") below its threshold.
    useful : float
        A word is mute too when less than this share of the area it wins on the scored
        observations lies in descriptions that rightly say it (0 = off): with the
        held-out fallback a word said on one object always explains that object, but
        a "gray" made of shaded white wins the shaded side of every white object and is
        said on none of them.
    """

    def __init__(
        self,
        corpus: Corpus,
        classifier: GaussianWords,
        proximity: float | None = None,
        seed_weighted: bool = False,
        spec_power: float = 4.0,
        shared_pool: bool = True,
        score: str = "train",
        consistency: float = 0.0,
        support: int = 0,
        useful: float = 0.0,
    ) -> None:
        if not 0.0 <= useful <= 1.0:
            raise ValueError(f"useful must be in [0, 1], got {useful!r}")
        self.useful = float(useful)
        if support < 0:
            raise ValueError(f"support must be >= 0, got {support!r}")
        self.support = int(support)
        if not 0.0 <= consistency < 1.0:
            raise ValueError(f"consistency must be in [0, 1), got {consistency!r}")
        self.consistency = float(consistency)
        if score not in ("train", "held_out"):
            raise ValueError(f"score must be 'train' or 'held_out', got {score!r}")
        if score == "held_out" and not hasattr(classifier, "predict_held_out"):
            raise ValueError("score='held_out' needs a classifier with predict_held_out")
        self.score = score
        self.shared_pool = shared_pool
        self.spec_power = spec_power
        self.c = corpus
        self.clf = classifier
        self.D = pairwise_distances(corpus.X)
        self.scale = float(self.D.max()) if proximity is None else float(proximity)
        if self.scale <= 0:
            self.scale = 1.0
        self.seed_weighted = seed_weighted
        self.specificity = self._specificity() if seed_weighted else None
        self.eligible = corpus.allowed.any(axis=1)
        self.K = corpus.n_words
        self.N = corpus.n_features
        self.Q = len(corpus.observations)

    def _specificity(self) -> np.ndarray:
        """(N, K): share of the (weight of the) features around each feature that were
        observed with each word — a cross-situational cue: the neighbourhood of a blue
        patch was seen almost only with "blue", that of a white patch with every word."""
        bw = self.scale / 2.0
        kern = np.exp(-0.5 * (self.D.astype(np.float64) / bw) ** 2) * self.c.w[None, :]
        num = kern @ self.c.allowed.astype(np.float64)
        return num / np.maximum(kern.sum(axis=1, keepdims=True), 1e-300)

    def _seed_probs(self, cand: np.ndarray, k: int) -> np.ndarray | None:
        p = self.c.w[cand] * (self.specificity[cand, k] ** self.spec_power + 1e-9)
        tot = p.sum()
        return p / tot if tot > 0 else None

    # ------------------------------------------------------------------ generation
    def random_genome(self, rng: np.random.Generator) -> np.ndarray:
        """Algorithm 5 (coherent belief generation), then coherence repair."""
        spec = self.specificity if self.specificity is not None else np.zeros((1, 1))
        a = _kernels.generate(
            self.D, self.c.allowed, self.eligible, self.c.w, spec, float(self.spec_power),
            self.scale, bool(self.shared_pool), bool(self.seed_weighted),
            int(rng.integers(0, 2**31 - 1)),
        )
        return self.repair(a, rng)

    # ------------------------------------------------------------------ coherence
    def repair(self, a: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Make every observation where u was said hold at least one feature in X(u).

        Takes the observation's unassigned feature nearest to X(u) (random when X(u) is
        empty); when all are taken, one whose word keeps another feature there."""
        c = self.c
        K = self.K
        a = a.copy()
        ok = a >= 0
        cnt = np.bincount(c.obs[ok] * K + a[ok], minlength=self.Q * K).reshape(self.Q, K)
        missing = np.argwhere(c.U & (cnt == 0))
        if missing.size == 0:
            return a
        for q, k in missing[rng.permutation(len(missing))]:
            s, e = c.starts[q], c.starts[q + 1]
            if cnt[q, k] > 0:
                continue
            seg = np.arange(s, e)
            members = np.flatnonzero(a == k)
            free = seg[a[seg] < 0]
            if free.size == 0:
                # steal from a word that keeps another feature in this observation
                own = a[seg]
                free = seg[cnt[q, own] > 1]
                if free.size == 0:
                    continue
            if members.size:
                dist = self.D[np.ix_(free, members)].mean(axis=1)
                f = int(free[np.argmin(dist)])
            else:
                f = int(rng.choice(free))
            old = a[f]
            if old >= 0:
                cnt[q, old] -= 1
            a[f] = k
            cnt[q, k] += 1
        return a

    # ------------------------------------------------------------------ fitness
    def describe_all(
        self, a: np.ndarray, fit: bool = True
    ) -> tuple[np.ndarray, GaussianWords]:
        said, clf, _ = self._describe(a, fit)
        return said, clf

    def _describe(
        self, a: np.ndarray, fit: bool = True
    ) -> tuple[np.ndarray, GaussianWords, np.ndarray]:
        """(Q, K) bool words the belief's classifier says about every observation, the
        classifier (fitted on every feature of the belief) and the first-pass word of
        every feature (for the consistency term).

        With ``score="held_out"`` the words are those said by the classifier fitted
        without the observation's own features, and the learned share thresholds come
        from these held-out descriptions; ``fit=False`` skips fitting the full
        classifier (the fitness does not need it)."""
        c = self.c
        clf = copy.copy(self.clf)
        explain = getattr(clf, "explain_away", False)
        if self.score == "held_out":
            lab, ll = clf.predict_held_out(c.X, a, self.K, c.w, c.obs, return_loglik=True)
            clf.n_words_ = self.K
            if fit:
                clf.fit(c.X, a, self.K, c.w)
        else:
            clf.fit(c.X, a, self.K, c.w)
            lab, _ = clf.predict(c.X)
            ll = clf._scores(c.X)[0] if explain else None
        sh = clf.describe_shares(lab, c.wv, c.obs, self.Q)
        if clf.learn_thresholds:
            tg = c.tagged
            clf.fit_thresholds(sh[tg], c.U[tg])
        mutes = (self.support > 0 or self.useful > 0) and not explain
        if mutes:
            sh, lab = self._mute(clf, sh, lab, ll if ll is not None else clf._scores(c.X)[0])
            if fit:
                clf.present_ = clf.present_ & ~clf.muted_
        if explain:
            said, _ = clf.explain_away_said(ll, lab, c.w, c.obs, self.Q)
            return said, clf, lab
        said = clf.said(sh)
        if mutes:
            said &= ~clf.muted_[None, :]
        return said, clf, lab

    def _mute(
        self, clf: GaussianWords, sh: np.ndarray, lab: np.ndarray, ll: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Silence the words said rightly on fewer than ``support`` tagged observations,
        or with less than ``useful`` of the area they win in rightly-said descriptions:
        their features take the next most probable word still speaking, and shares and
        thresholds are computed again, until no further word is silenced.
        Features rejected in the first pass (``lab < 0``) stay unnamed. Sets
        ``clf.muted_`` (K,) bool; returns the new shares and labels."""
        c = self.c
        tg = c.tagged
        rows = np.arange(len(lab))
        unnamed = lab < 0
        mute = np.zeros(self.K, dtype=bool)
        for _ in range(self.K):
            right = clf.said(sh)[tg] & c.U[tg]
            tp = np.sum(right, axis=0)
            won = sh[tg] if sh.ndim == 2 else np.nanmean(sh[tg], axis=1)
            useful = np.sum(np.where(right, won, 0.0), axis=0)
            new = ~mute & ((tp < self.support)
                           | (useful < self.useful * np.sum(won, axis=0)))
            if not new.any():
                break
            mute |= new
            llm = np.where(mute[None, :], -np.inf, ll)
            best = np.argmax(llm, axis=1)
            lab = np.where(unnamed | ~np.isfinite(llm[rows, best]), -1, best)
            sh = clf.describe_shares(lab, c.wv, c.obs, self.Q)
            if clf.learn_thresholds:
                clf.fit_thresholds(sh[tg], c.U[tg])
        clf.muted_ = mute
        return sh, lab

    def fitness(self, genome: np.ndarray) -> float:
        said, _, lab = self._describe(genome, fit=False)
        c = self.c
        t = c.tagged
        v = np.sum(said[t] ^ c.U[t], axis=1)  # Eq. 26
        f = float(np.mean(1.0 / (1.0 + v)))
        if self.consistency > 0:
            ok = (lab >= 0) & c.allowed[np.arange(self.N), np.maximum(lab, 0)]
            cons = np.bincount(c.obs, c.w * ok, minlength=self.Q)[t]  # c.w sums to 1 per obs
            f = (1.0 - self.consistency) * f + self.consistency * float(np.mean(cons))
        return f

    # ------------------------------------------------------------------ operators
    def crossover(self, a: np.ndarray, b: np.ndarray, rng: np.random.Generator):
        K = self.K
        if K < 2:
            return a.copy(), b.copy()
        cut = int(rng.integers(1, K))
        out = []
        for p1, p2 in ((a, b), (b, a)):
            child = np.full(self.N, -1, dtype=np.int64)
            head = (p1 >= 0) & (p1 < cut)
            tail = p2 >= cut
            child[head] = p1[head]
            child[tail & ~head] = p2[tail & ~head]
            both = np.flatnonzero(head & tail)  # repair: one owner, chosen at random
            if both.size:
                pick = rng.random(both.size) < 0.5
                child[both] = np.where(pick, p1[both], p2[both])
            out.append(self.repair(child, rng))
        return out[0], out[1]

    def mutate(self, genome: np.ndarray, rng: np.random.Generator, strength: float):
        a = genome.copy()
        n_words = int(min(self.K, max(1, round(strength))))
        for k in rng.choice(self.K, size=n_words, replace=False):
            aux = self.c.allowed[:, k] & ((a == -1) | (a == k))
            a[a == k] = -1
            cand = np.flatnonzero(aux)
            if cand.size == 0:
                continue
            if self.seed_weighted:
                seed_f = int(rng.choice(cand, p=self._seed_probs(cand, int(k))))
            else:
                seed_f = int(rng.choice(cand))
            _kernels.grow(a, int(k), aux, seed_f, self.D, self.scale,
                          int(rng.integers(0, 2**31 - 1)))
        return self.repair(a, rng)

    def key(self, genome: np.ndarray):
        return genome.tobytes()
