"""Observations, interpretations, beliefs and ambiguity (thesis §4.3.1–4.3.2, App. B).

Terms (spec §9): a *feature* is a vector a sensor perceives (e.g. the mean CIELAB colour
of one segment of an object); an *observation* ``o = (I_l, U_m)`` is the features seen
together with the set of words the tutor said then; an *interpretation* ``X(u) = (u, I_j)``
is the set of features the word ``u`` names; a *belief* ``B = {X(u) : u in U}`` gives every
word an interpretation such that **no feature belongs to two interpretations** (Eq. 25),
checked by :class:`Belief`.

Features are numbered globally in the order they were observed (observation 0's features
first), so a belief is stored compactly as an *assignment*: for every feature the index
of the word that claims it, or -1.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from ..errors import CuriosaError

__all__ = [
    "WordError",
    "ObservationError",
    "Observation",
    "Interpretation",
    "Belief",
    "Corpus",
    "detect_ambiguity",
    "check_words",
    "check_features",
    "view_weights",
]


class WordError(CuriosaError, KeyError):
    """A word the learner has never heard, or a word that is not a non-empty string."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ObservationError(CuriosaError, ValueError):
    """Features or utterances that cannot form an observation (wrong shape, empty, NaN)."""


def check_words(utterances: object, *, allow_empty: bool = False) -> tuple[str, ...]:
    """Validate a set of utterances: an iterable of non-empty strings (not a bare string).

    Returns the words sorted and de-duplicated, stripped and lower-cased.
    """
    if isinstance(utterances, (str, bytes)):
        raise WordError(
            f"utterances must be a list of words, not the single string {utterances!r}"
            " (write [" + repr(utterances) + "])"
        )
    try:
        items = list(utterances)  # type: ignore[call-overload]
    except TypeError:
        raise WordError(
            f"utterances must be a list of words, got {type(utterances).__name__}"
        ) from None
    out = set()
    for w in items:
        if not isinstance(w, str):
            raise WordError(f"every word must be a string, got {w!r} ({type(w).__name__})")
        s = w.strip().lower()
        if not s:
            raise WordError("empty word in the utterances")
        out.add(s)
    if not out and not allow_empty:
        raise WordError("an observation needs at least one word (the utterance is empty)")
    return tuple(sorted(out))


def check_features(
    features: object, weights: object = None, dim: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Validate a feature matrix ``(n, d)`` (a single ``(d,)`` vector is one feature) and
    optional non-negative weights (default 1 each). Returns float64 copies.

    Weights are ``(n,)`` (the area of each feature) or ``(n, g)``: the area of each
    feature in each of ``g`` views of the subject (so that a description rule can look
    at every view separately, see :class:`~.classifier.GaussianWords`). A ``(n, g)``
    matrix with ``n == 1`` or ``g == 1`` stays two-dimensional.
    """
    try:
        x = np.array(features, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ObservationError(f"features must be a numeric array: {exc}") from None
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ObservationError(
            f"features must be a non-empty (n, d) array, got shape {np.shape(features)}"
        )
    if dim is not None and x.shape[1] != dim:
        raise ObservationError(
            f"features have {x.shape[1]} dimension(s) but this learner's have {dim}"
        )
    if not np.all(np.isfinite(x)):
        raise ObservationError("features contain NaN or infinite values")
    if weights is None:
        w = np.ones(len(x))
    else:
        try:
            w = np.array(weights, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ObservationError(f"weights must be numeric: {exc}") from None
        per_view = w.ndim == 2 and w.shape[0] == len(x) and w.shape[1] >= 1
        if not per_view:
            w = w.reshape(-1)
            if w.shape != (len(x),):
                raise ObservationError(f"{len(x)} feature(s) but {w.size} weight(s)")
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ObservationError("weights must be finite, >= 0 and not all zero")
    return x, w


def view_weights(w: np.ndarray) -> np.ndarray:
    """``(n, g)`` per-view weights from ``(n,)`` (one view) or ``(n, g)`` weights."""
    w = np.asarray(w, dtype=float)
    return w[:, None] if w.ndim == 1 else w


@dataclass(frozen=True)
class Observation:
    """One observation ``o = (I_l, U_m)``.

    Attributes
    ----------
    features : (n, d) float ndarray
    utterances : tuple of str
        The tutor's words, sorted.
    weights : (n,) or (n, g) float ndarray
        How much of the subject each feature covers (e.g. the segment's area), overall or
        in each of g views; used by the default classifier to keep small impertinent
        features from producing words.
    """

    features: np.ndarray
    utterances: tuple[str, ...]
    weights: np.ndarray

    def to_dict(self) -> dict:
        return {
            "features": self.features.tolist(),
            "utterances": list(self.utterances),
            "weights": self.weights.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> Observation:
        x, w = check_features(d["features"], d.get("weights"))
        return cls(x, check_words(d["utterances"], allow_empty=True), w)


@dataclass(frozen=True)
class Interpretation:
    """``X(u) = (u, I_j)``: the global indices of the features the word names."""

    word: str
    features: frozenset[int]


@dataclass
class Belief:
    """A belief: one interpretation per word, no feature in two of them (Eq. 25).

    Raises
    ------
    ValueError
        If a feature index appears in two interpretations (the invariant).
    """

    interpretations: dict[str, Interpretation] = field(default_factory=dict)

    def __post_init__(self) -> None:
        owner: dict[int, str] = {}
        for w, x in self.interpretations.items():
            if x.word != w:
                raise ValueError(f"interpretation of {x.word!r} filed under {w!r}")
            for f in x.features:
                if f in owner:
                    raise ValueError(
                        f"feature {f} belongs to two interpretations: "
                        f"{owner[f]!r} and {w!r} (Eq. 25)"
                    )
                owner[f] = w

    @classmethod
    def from_assignment(cls, assignment: np.ndarray, words: Sequence[str]) -> Belief:
        """Build from an assignment vector (word index per feature, -1 = none)."""
        a = np.asarray(assignment)
        return cls(
            {
                w: Interpretation(w, frozenset(int(i) for i in np.flatnonzero(a == k)))
                for k, w in enumerate(words)
            }
        )

    def to_assignment(self, n_features: int, words: Sequence[str]) -> np.ndarray:
        a = np.full(n_features, -1, dtype=np.int64)
        index = {w: k for k, w in enumerate(words)}
        for w, x in self.interpretations.items():
            for f in x.features:
                a[f] = index[w]
        return a

    def __getitem__(self, word: str) -> Interpretation:
        return self.interpretations[word]


class Corpus:
    """All observations as flat arrays, for fast fitness evaluation.

    Attributes
    ----------
    words : list of str
        ``U``, sorted.
    X : (N, d) features of all observations, stacked; ``w`` (N,) their weights, each
        observation's weights normalised to sum 1; ``obs`` (N,) observation index.
    wv : (N, G) float
        Per-view weights (G = the most views of any observation; zero-padded), each
        observation's normalised to sum 1 (``w = wv.sum(axis=1)``).
    U : (Q, K) bool
        ``U[q, k]``: word k was said in observation q.
    allowed : (N, K) bool
        Feature n was observed with word k (it may be part of X(word k)).
    """

    def __init__(self, observations: Sequence[Observation], words: Sequence[str] | None = None):
        """``words``: the vocabulary (default every word heard); words the observations
        say that are not in it are ignored."""
        if not observations:
            raise ObservationError("no observation to learn from")
        self.observations = list(observations)
        heard = sorted({u for o in observations for u in o.utterances})
        self.words = list(words) if words is not None else heard
        index = {w: k for k, w in enumerate(self.words)}
        q_n = len(observations)
        self.X = np.concatenate([o.features for o in observations])
        vw = [view_weights(o.weights) for o in observations]
        g_n = max(v.shape[1] for v in vw)
        self.wv = np.concatenate(
            [np.pad(v / v.sum(), ((0, 0), (0, g_n - v.shape[1]))) for v in vw]
        )
        self.w = self.wv.sum(axis=1)
        self.obs = np.concatenate(
            [np.full(len(o.features), q, dtype=np.int64) for q, o in enumerate(observations)]
        )
        self.U = np.zeros((q_n, len(self.words)), dtype=bool)
        for q, o in enumerate(observations):
            for u in o.utterances:
                if u in index:  # a word left out of ``words`` (set aside) is not learned
                    self.U[q, index[u]] = True
        self.allowed = self.U[self.obs]
        self.tagged = self.U.any(axis=1)
        self.starts = np.concatenate(
            [[0], np.cumsum([len(o.features) for o in observations])]
        ).astype(np.int64)

    @property
    def n_features(self) -> int:
        return len(self.X)

    @property
    def n_words(self) -> int:
        return len(self.words)


def detect_ambiguity(
    utterance_sets: Iterable[Iterable[str]], *, singletons: bool = True
) -> tuple[set[str], set[str]]:
    """Algorithm 4 (Appendix B) with the spec's correction (``a Δ b -> D``).

    For every pair of distinct utterance sets a, b (minus the words already
    disambiguated): if ``|a ∩ b| = 1`` that word is disambiguated ("the only thing the two
    observations share is called u"); else if ``|a Δ b| = 1`` that word is ("the only
    difference is called u"). Repeats until nothing changes.

    Parameters
    ----------
    utterance_sets : iterable of iterables of str
    singletons : bool
        Also treat a set with a single word left (after removing disambiguated words) as
        disambiguating it (an observation named by one word only). The printed algorithm
        only looks at pairs; a lone "yellow" object is unambiguous to any reader, so the
        default config enables this, the thesis config does not.

    Returns
    -------
    (disambiguated, ambiguous) : two sets of words
    """
    sets = {frozenset(s) for s in utterance_sets}
    sets.discard(frozenset())
    all_words = set().union(*sets) if sets else set()
    d: set[str] = set()
    changed = True
    while changed:
        changed = False
        if singletons:
            for a in sets:
                rest = a - d
                if len(rest) == 1:
                    d |= rest
                    changed = True
        for a, b in combinations(sets, 2):
            a2, b2 = a - d, b - d
            inter = a2 & b2
            sym = a2 ^ b2
            if len(inter) == 1:
                d |= inter
                changed = True
            elif len(sym) == 1:
                d |= sym
                changed = True
    return d, all_words - d
