"""Scores of a salient-object result against a ground-truth mask.

Two families:

* **The thesis's metric** (Eq. 12, after Liu et al. 2011), on a *binary* extraction:
  ``P = Σ g·a / Σ a``, ``R = Σ g·a / Σ g``, ``F = (1 + α)·P·R / (α·P + R)`` with α = 0.5,
  computed per image and then averaged over images (P, R and F each averaged on its own,
  so the mean F is not the F of the mean P and R). Edge cases, which Eq. 12 leaves
  undefined (0/0):

  ============================  =====  =====  =====
  case                           P      R      F
  ============================  =====  =====  =====
  empty prediction, object       0      0      0
  empty prediction, empty mask   1      1      1
  prediction, empty mask         0      1      0
  prediction misses the object   0      0      0
  ============================  =====  =====  =====

  An empty prediction earns nothing (counting P = 1 there would reward finding nothing);
  an empty mask is matched only by an empty prediction.

* **The community's metrics**, through ``pysodmetrics`` 1.6.2 (pinned in pyproject), on a
  *map* in [0, 1]: Fβ with β² = 0.3 at the adaptive threshold (2 × mean, at most 1) and the
  maximum over 256 thresholds of the F curve averaged over images ("max-F"), MAE,
  S-measure (α = 0.5) and E-measure (adaptive threshold, and mean over thresholds; clipped
  at 1, as pysodmetrics' ε can lift a perfect score to 1 + 1e-5). Each
  map is min–max normalised per image first, as the standard toolbox (``mapminmax``)
  does when it reads saved maps, so figures can be set beside published ones; a constant
  map is left as it is. pysodmetrics also gives the precision–recall curve (mean P and R
  at each of the 256 thresholds).

:class:`MapMetrics` collects per-image results (and merges across workers);
:func:`thesis_prf`, :func:`f_beta`, :func:`map_scores` are the per-image functions.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError

#: The thesis's α in Eq. 12.
THESIS_ALPHA = 0.5
#: The community's β² for Fβ.
BETA2 = 0.3
#: Number of thresholds in the pysodmetrics curves (0, 1, ..., 255 on the 8-bit map).
N_THRESHOLDS = 256


@dataclass(frozen=True)
class PRF:
    """Precision, recall and F of one binary prediction."""

    precision: float
    recall: float
    f: float

    def as_dict(self) -> dict[str, float]:
        return {"precision": self.precision, "recall": self.recall, "f": self.f}


def _check_pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred)
    gt = np.asarray(gt)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise ParameterError(
            f"prediction {pred.shape} and ground truth {gt.shape} must be 2-D and the same shape"
        )
    return pred, gt.astype(bool, copy=False)


def _weighted_f(p: float, r: float, weight: float) -> float:
    if p <= 0.0 or r <= 0.0:
        return 0.0
    return (1.0 + weight) * p * r / (weight * p + r)


def thesis_prf(pred: np.ndarray, gt: np.ndarray, alpha: float = THESIS_ALPHA) -> PRF:
    """Eq. 12 of the thesis on one image.

    Parameters
    ----------
    pred : (H, W) bool (or 0/1) array
        The binary extraction (for curiosa: the union of the fragments' masks).
    gt : (H, W) bool array
        The ground-truth mask.
    alpha : float
        Weight of precision; the thesis uses 0.5.

    Returns
    -------
    PRF
        See the module docs for the empty-prediction and empty-mask cases.
    """
    pred, gt = _check_pair(pred, gt)
    if not alpha > 0:
        raise ParameterError(f"alpha must be > 0, got {alpha}")
    a = pred.astype(bool, copy=False)
    n_pred = int(np.count_nonzero(a))
    n_gt = int(np.count_nonzero(gt))
    if n_gt == 0:
        return PRF(1.0, 1.0, 1.0) if n_pred == 0 else PRF(0.0, 1.0, 0.0)
    if n_pred == 0:
        return PRF(0.0, 0.0, 0.0)
    tp = int(np.count_nonzero(a & gt))
    p = tp / n_pred
    r = tp / n_gt
    return PRF(p, r, _weighted_f(p, r, alpha))


def f_beta(pred: np.ndarray, gt: np.ndarray, beta2: float = BETA2) -> float:
    """Fβ (β² = 0.3 by default) of a *binary* prediction, with the same edge cases as
    :func:`thesis_prf` (it is Eq. 12 with α = β²)."""
    return thesis_prf(pred, gt, alpha=beta2).f


def mean_prf(scores: list[PRF]) -> PRF:
    """Average of per-image P, R and F (each on its own), as the thesis reports them."""
    if not scores:
        return PRF(float("nan"), float("nan"), float("nan"))
    arr = np.array([(s.precision, s.recall, s.f) for s in scores], np.float64)
    m = arr.mean(axis=0)
    return PRF(float(m[0]), float(m[1]), float(m[2]))


def paired_difference(
    a: np.ndarray, b: np.ndarray, n_boot: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Mean of ``a - b`` over images with a paired bootstrap confidence interval.

    Two methods scored on the same images differ by less than their spreads suggest:
    resampling the images (not the methods separately) gives the interval a reader
    needs to tell "ahead" from "level".

    Parameters
    ----------
    a, b : (N,) float ndarray
        Per-image scores of two methods on the same N images (NaN pairs are dropped).
    n_boot : int
        Bootstrap resamples.
    level : float in (0, 1)
        Confidence level of the percentile interval.
    seed : int
        Seed of the resampling (the result is deterministic).

    Returns
    -------
    (mean, low, high) : tuple of float
        NaN for all three when no pair is left.
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ParameterError(f"a and b must be 1-D of one length, got {a.shape} and {b.shape}")
    if not 0.0 < level < 1.0:
        raise ParameterError(f"level must be in (0, 1), got {level!r}")
    d = a - b
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, d.size, (n_boot, d.size))].mean(axis=1)
    tail = (1.0 - level) / 2.0 * 100.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return float(d.mean()), float(lo), float(hi)


def normalize_map(sal: np.ndarray) -> np.ndarray:
    """A map as float64 in [0, 1], min–max stretched (a constant map is clipped, not
    stretched), as the community toolbox prepares saved maps."""
    s = np.asarray(sal, dtype=np.float64)
    if not np.all(np.isfinite(s)):
        raise ParameterError("saliency map holds NaN or infinite values")
    lo, hi = float(s.min()), float(s.max())
    if hi > lo:
        return (s - lo) / (hi - lo)
    return np.clip(s, 0.0, 1.0)


@dataclass
class MapScore:
    """Community metrics of one map against one mask (from pysodmetrics).

    The ``*_curve`` arrays have 256 entries, threshold 0..255 on the 8-bit map, in the
    order pysodmetrics gives them (index 0 is the *highest* threshold).
    """

    fbeta_adaptive: float
    mae: float
    s_measure: float
    e_adaptive: float
    fbeta_curve: np.ndarray = field(repr=False)
    precision_curve: np.ndarray = field(repr=False)
    recall_curve: np.ndarray = field(repr=False)
    e_curve: np.ndarray = field(repr=False)


def _sod():
    import py_sod_metrics as sod

    return sod


def map_scores(sal: np.ndarray, gt: np.ndarray, normalize: bool = True) -> MapScore:
    """pysodmetrics' Fβ (adaptive and curve), MAE, S-measure and E-measure of one map.

    Parameters
    ----------
    sal : (H, W) float array in [0, 1]
        A saliency map, or a binary prediction as 0/1.
    gt : (H, W) bool array
    normalize : bool
        Min–max stretch the map first (see the module docs).

    Returns
    -------
    MapScore
    """
    sal, gt = _check_pair(sal, gt)
    pred = normalize_map(sal) if normalize else np.asarray(sal, np.float64)
    if not normalize and (pred.min() < 0 or pred.max() > 1):
        raise ParameterError("saliency map values must lie in [0, 1]")
    sod = _sod()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Fmeasure's "will be removed" notice
        fm = sod.Fmeasure(beta=BETA2)
    fm.step(pred, gt, normalize=False)
    mae = sod.MAE()
    mae.step(pred, gt, normalize=False)
    sm = sod.Smeasure()
    sm.step(pred, gt, normalize=False)
    em = sod.Emeasure()
    em.step(pred, gt, normalize=False)
    return MapScore(
        fbeta_adaptive=float(fm.adaptive_fms[0]),
        mae=float(mae.maes[0]),
        s_measure=float(sm.sms[0]),
        e_adaptive=min(1.0, float(em.adaptive_ems[0])),
        fbeta_curve=np.asarray(fm.changeable_fms[0], np.float64),
        precision_curve=np.asarray(fm.precisions[0], np.float64),
        recall_curve=np.asarray(fm.recalls[0], np.float64),
        e_curve=np.minimum(np.asarray(em.changeable_ems[0], np.float64).ravel(), 1.0),
    )


@dataclass
class MapMetrics:
    """Running sums of :class:`MapScore` over images; mergeable across workers.

    ``add`` one image at a time, ``merge`` partial sums from other batches, ``summary()``
    for the dataset figures.
    """

    n: int = 0
    fbeta_adaptive: float = 0.0
    mae: float = 0.0
    s_measure: float = 0.0
    e_adaptive: float = 0.0
    fbeta_curve: np.ndarray = field(default_factory=lambda: np.zeros(N_THRESHOLDS))
    precision_curve: np.ndarray = field(default_factory=lambda: np.zeros(N_THRESHOLDS))
    recall_curve: np.ndarray = field(default_factory=lambda: np.zeros(N_THRESHOLDS))
    e_curve: np.ndarray = field(default_factory=lambda: np.zeros(N_THRESHOLDS))

    def add(self, s: MapScore) -> None:
        self.n += 1
        self.fbeta_adaptive += s.fbeta_adaptive
        self.mae += s.mae
        self.s_measure += s.s_measure
        self.e_adaptive += s.e_adaptive
        self.fbeta_curve += s.fbeta_curve
        self.precision_curve += s.precision_curve
        self.recall_curve += s.recall_curve
        self.e_curve += s.e_curve

    def merge(self, other: MapMetrics) -> None:
        self.n += other.n
        self.fbeta_adaptive += other.fbeta_adaptive
        self.mae += other.mae
        self.s_measure += other.s_measure
        self.e_adaptive += other.e_adaptive
        self.fbeta_curve += other.fbeta_curve
        self.precision_curve += other.precision_curve
        self.recall_curve += other.recall_curve
        self.e_curve += other.e_curve

    def summary(self) -> dict:
        """Dataset figures: ``fbeta_adaptive`` (mean over images), ``fbeta_max`` (max of
        the mean F curve), ``fbeta_mean`` (mean of the mean curve), ``mae``,
        ``s_measure``, ``e_adaptive``, ``e_mean`` (mean of the mean E curve), and the
        mean ``pr_curve`` (``precision``, ``recall``, 256 points each)."""
        if self.n == 0:
            nan = float("nan")
            return dict(
                fbeta_adaptive=nan,
                fbeta_max=nan,
                fbeta_mean=nan,
                mae=nan,
                s_measure=nan,
                e_adaptive=nan,
                e_mean=nan,
                n=0,
                pr_curve={"precision": [], "recall": []},
            )
        k = float(self.n)
        fcurve = self.fbeta_curve / k
        return {
            "n": self.n,
            "fbeta_adaptive": self.fbeta_adaptive / k,
            "fbeta_max": float(fcurve.max()),
            "fbeta_mean": float(fcurve.mean()),
            "mae": self.mae / k,
            "s_measure": self.s_measure / k,
            "e_adaptive": self.e_adaptive / k,
            "e_mean": float((self.e_curve / k).mean()),
            "pr_curve": {
                "precision": [round(float(v), 5) for v in self.precision_curve / k],
                "recall": [round(float(v), 5) for v in self.recall_curve / k],
            },
        }
