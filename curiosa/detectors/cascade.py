"""A Viola-Jones cascade trained here from a group's fragments, run by OpenCV (thesis 3.5.2.2).

OpenCV 4 and 5 ship cascade *detection* only (``cv2.CascadeClassifier``), not the
``opencv_traincascade`` trainer, so the trainer is written here:

* integral images and the upright Haar-like features of OpenCV's BASIC set (two-, three-
  and four-rectangle), evaluated by numba kernels (:mod:`curiosa.detectors._haar`) with
  OpenCV's exact single-precision arithmetic and variance normalisation;
* Gentle AdaBoost with decision stumps (OpenCV's default ``GAB``, depth-1 trees) on
  quantised feature values, a random subset of the features per stage;
* an attentional cascade: every stage grows until its false-alarm rate is at most
  ``max_false_alarm`` while keeping ``min_hit_rate`` of the positives, and is trained only
  on the negative windows that pass the stages before it, mined from the negative images
  at several scales;
* positives: the fragments cut out by their masks, augmented to thousands (brightness,
  contrast, perspective, rotation, scale, shift, blur, noise) over background patches taken
  from the negatives; negatives: the source images with the object painted black (as the
  thesis does) plus any background image;
* export to the XML written by ``opencv_traincascade`` so that ``cv2.CascadeClassifier``
  loads it; :meth:`CascadeTrainer.predict` evaluates the same cascade in Python and agrees
  with OpenCV window for window.

Example
-------
>>> det = CascadeTrainer(window=(24, 24), n_stages=10).fit(fragments, masks, backgrounds)
>>> det.to_xml("object.xml")
>>> boxes = det.detect(rgb_image)   # list of (x, y, w, h)
"""

from __future__ import annotations

import math
import os
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import cv2
import numpy as np

from .._validate import check_int
from ..errors import ParameterError
from ..paths import shared_data
from . import _haar

__all__ = [
    "CascadeTrainer",
    "NoStageTrained",
    "group_rectangles",
    "Stump",
    "augment_positives",
    "boost_stumps",
    "integral_image",
    "object_window",
    "run_cascade_benchmark",
    "train_cascade",
    "truncate_cascade",
]

integral_image = _haar.integral_image


def group_rectangles(rects, group_threshold: int, eps: float = 0.2
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.groupRectangles(rects, group_threshold, eps)``'s rectangles and weights, in
    its order, without comparing every pair of rectangles
    (:func:`curiosa.detectors._haar.group_rectangles_kernel`): a weak cascade passes
    thousands of windows, and OpenCV's grouping then took 0.6 s for 16,000 of them
    against 24 ms. Of a grid of 26,000 windows over a 320 x 240 frame at every scale
    (scratch timing, session 26) it takes 39 ms, against 108 ms for session 25's sweep
    along x; of 86,000, 161 against 970 ms.

    Parameters
    ----------
    rects : (n, 4) int array-like
        ``x, y, w, h`` windows (``detectMultiScale`` with ``minNeighbors=0``).
    group_threshold : int
        A class needs more than this many windows; 0 or less: ``rects`` unchanged, each
        of weight 1.
    eps : float, default 0.2

    Returns
    -------
    (m, 4) int64 array, (m,) int64 array
    """
    r = np.ascontiguousarray(np.asarray(rects, np.int64).reshape(-1, 4))
    return _haar.group_rectangles_kernel(r, int(group_threshold), float(eps))


class NoStageTrained(ParameterError):
    """The cascade has no stage: the time budget ran out first, or too few negatives or
    positives were left (the message says which, from ``stop_reason_``)."""


@dataclass(frozen=True)
class Stump:
    """One weak classifier: ``left if feature(window) < threshold else right``.

    ``feature`` indexes :attr:`CascadeTrainer.features_`; threshold and leaves are float32
    values, exactly the ones written to the XML.
    """

    feature: int
    threshold: float
    left: float
    right: float


# --------------------------------------------------------------------------- image helpers


def _gray(img: np.ndarray) -> np.ndarray:
    """RGB (curiosa's layout) or grey uint8 -> grey uint8, as OpenCV's RGB2GRAY."""
    a = np.asarray(img)
    if a.dtype != np.uint8:
        raise ParameterError(f"images must be uint8, got {a.dtype}")
    if a.ndim == 2:
        return np.ascontiguousarray(a)
    if a.ndim == 3 and a.shape[2] == 3:
        return cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
    if a.ndim == 3 and a.shape[2] == 1:
        return np.ascontiguousarray(a[:, :, 0])
    raise ParameterError(f"images must be (H, W) or (H, W, 3), got shape {a.shape}")


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def object_window(
    bbox: tuple[int, int, int, int], window: tuple[int, int], margin: float
) -> tuple[float, float, float, float]:
    """The detection window (x, y, w, h) that frames an object's (x0, y0, x1, y1) bbox.

    Positives are made with the object's larger side (relative to the window's aspect)
    filling ``1 - 2 * margin`` of the window, centred; a correct detection is expected
    near this rectangle.
    """
    x0, y0, x1, y1 = bbox
    ww, wh = window
    s = max((x1 - x0) / ww, (y1 - y0) / wh) / (1.0 - 2.0 * margin)
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    return cx - s * ww / 2.0, cy - s * wh / 2.0, s * ww, s * wh


def augment_positives(
    fragments: list[np.ndarray],
    masks: list[np.ndarray],
    backgrounds: list[np.ndarray],
    n: int,
    window: tuple[int, int] = (24, 24),
    *,
    margin: float = 0.08,
    max_rotation: float = 10.0,
    perspective: float = 0.06,
    scale_jitter: float = 0.06,
    shift_jitter: float = 0.04,
    contrast: tuple[float, float] = (0.6, 1.4),
    brightness: tuple[float, float] = (-40.0, 40.0),
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Augment cut-out fragments into ``n`` grey positive windows (thesis: thousands).

    Each sample takes a random fragment, rotates it by up to ``max_rotation`` degrees,
    warps it by a random perspective (corners moved by up to ``perspective`` of the side),
    jitters its scale and position, changes its contrast and brightness, composites it by
    its (warped, anti-aliased) mask over a random background patch, and reduces it to the
    window size (area or bilinear resampling, sometimes a slight blur, some noise).

    Parameters
    ----------
    fragments : list of (h, w, 3) or (h, w) uint8 ndarrays
    masks : list of (h, w) bool ndarrays
        Object pixels of each fragment.
    backgrounds : list of uint8 ndarrays
        Images to take background patches from (patches with more than 5 % of pure black,
        e.g. a painted-out object, are drawn again); grey noise when none is found.
    n : int
        Number of samples.
    window : (width, height)
    margin : float
        Free border around the object's larger side, as a fraction of the window.
    rng : numpy Generator, optional

    Returns
    -------
    (n, height, width) uint8 ndarray
    """
    rng = np.random.default_rng(0) if rng is None else rng
    ww, wh = window
    up = 3
    cw, ch = ww * up, wh * up
    objs = []
    for frag, m in zip(fragments, masks, strict=True):
        g = _gray(frag)
        m = np.asarray(m, bool)
        bb = _bbox(m)
        if bb is None:
            continue
        x0, y0, x1, y1 = bb
        objs.append((g[y0:y1, x0:x1].astype(np.float32), m[y0:y1, x0:x1].astype(np.float32)))
    if not objs:
        raise ParameterError("no fragment has a non-empty mask")
    bgs = [_gray(b) for b in backgrounds if min(np.asarray(b).shape[:2]) >= 8]
    out = np.empty((n, wh, ww), np.uint8)
    corners = np.float32([[0, 0], [cw, 0], [cw, ch], [0, ch]])
    for i in range(n):
        g, m = objs[int(rng.integers(len(objs)))]
        oh, ow = g.shape
        # object's larger side fills (1 - 2 margin) of the canvas, with scale jitter
        s = min(cw / ow, ch / oh) * (1.0 - 2.0 * margin)
        s *= math.exp(rng.uniform(-scale_jitter, scale_jitter))
        if s < 0.8:  # pre-shrink with area averaging so the warp does not alias
            g = cv2.resize(g, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
            m = cv2.resize(m, (g.shape[1], g.shape[0]), interpolation=cv2.INTER_AREA)
            s_rest = 1.0
        else:
            s_rest = s
        oh, ow = g.shape
        ang = rng.uniform(-max_rotation, max_rotation)
        cx = cw / 2 + rng.uniform(-shift_jitter, shift_jitter) * cw
        cy = ch / 2 + rng.uniform(-shift_jitter, shift_jitter) * ch
        a = cv2.getRotationMatrix2D((ow / 2.0, oh / 2.0), ang, s_rest)
        a[0, 2] += cx - ow / 2.0
        a[1, 2] += cy - oh / 2.0
        aff = np.vstack([a, [0.0, 0.0, 1.0]])
        jit = corners + rng.uniform(-perspective, perspective, (4, 2)).astype(np.float32) * [
            cw,
            ch,
        ]
        hp = cv2.getPerspectiveTransform(corners, jit.astype(np.float32))
        hm = hp @ aff
        # photometric change of the object
        gain = rng.uniform(*contrast)
        mu = float((g * m).sum() / max(m.sum(), 1.0))
        go = (g - mu) * gain + mu + rng.uniform(*brightness)
        obj = cv2.warpPerspective(go, hm, (cw, ch), flags=cv2.INTER_LINEAR)
        alpha = cv2.warpPerspective(m, hm, (cw, ch), flags=cv2.INTER_LINEAR)
        bg = None
        for _ in range(8 if bgs else 0):  # avoid the painted-black parts of negatives
            b = bgs[int(rng.integers(len(bgs)))]
            bh, bw = b.shape
            side = rng.uniform(0.3, 1.0) * min(bh, bw)
            pw = max(8, int(side * cw / max(cw, ch)))
            ph = max(8, int(side * ch / max(cw, ch)))
            pw, ph = min(pw, bw), min(ph, bh)
            bx = int(rng.integers(0, bw - pw + 1))
            by = int(rng.integers(0, bh - ph + 1))
            patch = b[by : by + ph, bx : bx + pw]
            if (patch == 0).mean() < 0.05:
                bg = cv2.resize(patch, (cw, ch), interpolation=cv2.INTER_AREA).astype(np.float32)
                break
        if bg is None:
            bg = rng.normal(128.0, 40.0, (ch, cw)).astype(np.float32)
        comp = alpha * obj + (1.0 - alpha) * bg
        if rng.random() < 0.3:
            comp = cv2.GaussianBlur(comp, (0, 0), rng.uniform(0.5, 1.5))
        interp = cv2.INTER_AREA if rng.random() < 0.5 else cv2.INTER_LINEAR
        small = cv2.resize(comp, (ww, wh), interpolation=interp)
        small += rng.normal(0.0, rng.uniform(0.0, 4.0), small.shape).astype(np.float32)
        out[i] = np.clip(np.rint(small), 0, 255).astype(np.uint8)
    return out


# --------------------------------------------------------------------------- negatives


class _NegativeMiner:
    """Windows of the negative images that pass the current cascade, at several scales.

    Every image (and its mirror image when ``flip``) is seen at the scales
    ``max_scale, max_scale / f, max_scale / f**2, ...`` down to the window size. The
    (image, scale) levels are visited in a shuffled cyclic order that carries over from
    one stage to the next, each level scanned on a grid with a random offset; at most
    ``per_level`` windows are taken from one level so the sample stays diverse.
    """

    def __init__(
        self,
        images: list[np.ndarray],
        window: tuple[int, int],
        scale_factor: float,
        step: int,
        rng: np.random.Generator,
        max_scale: float = 1.0,
        flip: bool = False,
    ) -> None:
        self.images = [_gray(im) for im in images]
        if flip:
            self.images += [np.ascontiguousarray(im[:, ::-1]) for im in self.images]
        self.window = window
        self.step = step
        self.rng = rng
        ww, wh = window
        self.levels: list[tuple[int, float]] = []
        for k, im in enumerate(self.images):
            h, w = im.shape
            s = float(max_scale)
            while w * s >= ww + 1 and h * s >= wh + 1:
                self.levels.append((k, s))
                s /= scale_factor
        if not self.levels:
            raise ParameterError(f"no negative image is larger than the {ww}x{wh} detection window")
        self.order = rng.permutation(len(self.levels))
        self.visits = np.zeros(len(self.levels), np.int64)
        self.pos = 0

    def n_windows(self) -> int:
        """All windows of all levels (every pixel position)."""
        ww, wh = self.window
        tot = 0
        for k, s in self.levels:
            h, w = self.images[k].shape
            tot += max(0, round(w * s) - ww + 1) * max(0, round(h * s) - wh + 1)
        return tot

    def mine(
        self, cascade: tuple, n_needed: int, deadline: float | None = None
    ) -> tuple[np.ndarray, int, int]:
        """Collect up to ``n_needed`` windows that pass ``cascade``.

        Levels are visited until enough windows are found or every window of every level
        has been tried once (``step**2`` visits per level, each with the next grid offset),
        or ``time.perf_counter()`` passes ``deadline`` (then ``self.timed_out`` is set).

        Returns the (M, height, width) uint8 windows, the number of windows evaluated and
        the number of those that passed (their ratio estimates the cascade's false-alarm
        rate per window).
        """
        ww, wh = self.window
        st = self.step
        per_level = max(4, int(math.ceil(2.0 * n_needed / min(len(self.levels), 400))))
        got: list[np.ndarray] = []
        n_got = 0
        tried = 0
        passed = 0
        self.timed_out = False
        for _ in range(st * st * len(self.levels)):
            if deadline is not None and time.perf_counter() > deadline:
                self.timed_out = True
                break
            li = int(self.order[self.pos])
            self.pos += 1
            if self.pos == len(self.order):
                self.pos = 0
                self.order = self.rng.permutation(len(self.levels))
            k, s = self.levels[li]
            v = int(self.visits[li]) % (st * st)
            self.visits[li] += 1
            im = self.images[k]
            if s != 1.0:
                sz = (int(round(im.shape[1] * s)), int(round(im.shape[0] * s)))
                if sz[0] < ww + 1 or sz[1] < wh + 1:
                    continue
                im = cv2.resize(im, sz, interpolation=cv2.INTER_LINEAR)
            ii, sq = _haar.integral_image(im)
            ox, oy = v % st, v // st
            ok = _haar.scan_level(ii, sq, ww, wh, st, ox, oy, *cascade)
            tried += ok.size
            jy, ix = np.nonzero(ok)
            passed += jy.size
            if jy.size == 0:
                continue
            gx, gy = ox + ix * st, oy + jy * st
            hit = np.arange(jy.size)
            take = min(per_level, n_needed - n_got)
            if hit.size > take:
                hit = self.rng.choice(hit, take, replace=False)
            for t in hit:
                x, y = gx[t], gy[t]
                got.append(im[y : y + wh, x : x + ww].copy())
            n_got += hit.size
            if n_got >= n_needed:
                break
        arr = np.stack(got) if got else np.zeros((0, wh, ww), np.uint8)
        return arr, tried, passed


# --------------------------------------------------------------------------- the trainer


class CascadeTrainer:
    """Viola-Jones cascade of boosted Haar stumps, trained here, detected by OpenCV.

    Parameters
    ----------
    window : (width, height)
        Detection window in pixels (OpenCV's ``-w -h``).
    n_stages : int
        Maximum number of stages; training stops earlier when the negatives run out.
    min_hit_rate : float
        Fraction of the positives every stage must keep.
    max_false_alarm : float
        A stage is complete when at most this fraction of its negatives passes it.
    n_positives : int
        Augmented positive windows generated from the fragments.
    n_negatives : int, optional
        Negative windows per stage (default: as many as the positives).
    max_weak_per_stage : int
        Cap on the stumps of one stage.
    max_features : int
        Features drawn at random (without replacement) for each stage; all of them when
        the window has fewer.
    n_bins : int
        Quantisation of the feature values for the stump search (at most 256).
    mode : {"BASIC", "CORE"}
        Haar feature set.
    scale_factor : float
        Pyramid step between the scales at which negatives are mined.
    neg_max_scale : float
        Largest scale of the negative images (above 1: also upsampled, which gives more
        and smoother background windows when the negative images are few).
    neg_flip : bool
        Also mine the mirror images of the negatives.
    neg_step : int
        Grid step (pixels) of the negative scan.
    min_acceptance : float
        Stop when fewer than this fraction of the negative windows pass the cascade.
    max_training_time : float, optional
        Seconds after which no new stage is started (the stages trained so far are kept).
    margin : float
        Free border around the object in the positive windows.
    augment : dict, optional
        Extra keyword arguments for :func:`augment_positives`.
    random_state : int
    progress : bool
        Show a tqdm bar over the stages.

    Attributes
    ----------
    stages_ : list of (list of Stump, float)
        Stumps and float32 threshold of every stage.
    features_ : (F, 3, 4) int32 ndarray and weights_ (F, 3) float32
        The features the stumps use (``Stump.feature`` indexes them).
    training_time_ : float
        Seconds spent in :meth:`fit`.
    report_ : list of dict
        Per stage: positives and negatives used, stumps, hit rate and false-alarm rate on
        its training set, the fraction of negative windows that reached it, seconds.
    positives_ : (N, h, w) uint8 ndarray
        The augmented positives (kept for inspection).
    n_negative_images_ : int
        Negative images mined: the blacked-out sources plus ``negative_images``.
    n_negative_windows_ : int
        Windows in them over all mining scales (and mirror images).
    """

    def __init__(
        self,
        window: tuple[int, int] = (24, 24),
        n_stages: int = 12,
        min_hit_rate: float = 0.995,
        max_false_alarm: float = 0.5,
        n_positives: int = 2000,
        n_negatives: int | None = None,
        max_weak_per_stage: int = 60,
        max_features: int = 12000,
        n_bins: int = 256,
        mode: str = "BASIC",
        scale_factor: float = 1.25,
        neg_max_scale: float = 2.0,
        neg_flip: bool = True,
        neg_step: int = 1,
        min_acceptance: float = 2e-6,
        max_training_time: float | None = None,
        margin: float = 0.08,
        augment: dict[str, Any] | None = None,
        random_state: int = 0,
        progress: bool = True,
    ) -> None:
        self.window = window
        self.n_stages = n_stages
        self.min_hit_rate = min_hit_rate
        self.max_false_alarm = max_false_alarm
        self.n_positives = n_positives
        self.n_negatives = n_negatives
        self.max_weak_per_stage = max_weak_per_stage
        self.max_features = max_features
        self.n_bins = n_bins
        self.mode = mode
        self.scale_factor = scale_factor
        self.neg_max_scale = neg_max_scale
        self.neg_flip = neg_flip
        self.neg_step = neg_step
        self.min_acceptance = min_acceptance
        self.max_training_time = max_training_time
        self.margin = margin
        self.augment = augment
        self.random_state = random_state
        self.progress = progress

    # ------------------------------------------------------------------ checks

    def _check_params(self) -> None:
        ww, wh = (int(v) for v in self.window)
        if ww < 6 or wh < 6 or ww > 128 or wh > 128:
            raise ParameterError(f"window must be between 6x6 and 128x128, got {self.window}")
        if not 0.5 < self.min_hit_rate <= 1.0:
            raise ParameterError(f"min_hit_rate must be in (0.5, 1], got {self.min_hit_rate}")
        if not 0.0 < self.max_false_alarm < 1.0:
            raise ParameterError(f"max_false_alarm must be in (0, 1), got {self.max_false_alarm}")
        if self.n_stages < 1 or self.max_weak_per_stage < 1:
            raise ParameterError("n_stages and max_weak_per_stage must be at least 1")
        if self.n_positives < 10:
            raise ParameterError(f"n_positives must be at least 10, got {self.n_positives}")
        if not 2 <= self.n_bins <= 256:
            raise ParameterError(f"n_bins must be in [2, 256], got {self.n_bins}")
        if self.scale_factor <= 1.0:
            raise ParameterError(f"scale_factor must be > 1, got {self.scale_factor}")

    # ------------------------------------------------------------------ fitting

    def fit(
        self,
        fragments_or_images: list[np.ndarray],
        masks: list[np.ndarray | None] | None = None,
        negative_images: list[np.ndarray] | None = None,
    ) -> CascadeTrainer:
        """Train the cascade.

        Parameters
        ----------
        fragments_or_images : list of (h, w, 3) RGB or (h, w) uint8 ndarrays, or Fragments
            Cut-out fragments of one object, or whole source images containing it, or
            :class:`curiosa.Fragment` objects (their source image and mask are used).
        masks : list of (h, w) bool ndarrays or None, optional
            The object's pixels in each; ``None`` means the whole array. The object is
            cut out at its mask's bounding box for the positives; a source image larger
            than that box also yields a negative image: itself with the box painted black.
        negative_images : list of uint8 ndarrays, optional
            Images without the object (backgrounds).

        Returns
        -------
        self
        """
        from tqdm import tqdm

        self._check_params()
        t0 = time.perf_counter()
        rng = np.random.default_rng(self.random_state)
        ww, wh = (int(v) for v in self.window)
        self.window = (ww, wh)
        items = list(fragments_or_images)
        if (
            masks is None
            and items
            and all(getattr(f, "image", None) is not None and hasattr(f, "mask") for f in items)
        ):
            fragments_or_images = [f.image for f in items]
            masks = [f.mask for f in items]
        if masks is None:
            masks = [None] * len(fragments_or_images)
        if len(masks) != len(fragments_or_images):
            raise ParameterError(
                f"{len(fragments_or_images)} images but {len(masks)} masks were given"
            )
        if not fragments_or_images:
            raise ParameterError("at least one fragment is needed")
        frags, fmasks, negs = [], [], []
        for img, m in zip(fragments_or_images, masks, strict=True):
            g = _gray(img)
            m = np.ones(g.shape, bool) if m is None else np.asarray(m, bool)
            if m.shape != g.shape:
                raise ParameterError(f"mask shape {m.shape} does not match image {g.shape}")
            bb = _bbox(m)
            if bb is None:
                continue
            x0, y0, x1, y1 = bb
            frags.append(g[y0:y1, x0:x1])
            fmasks.append(m[y0:y1, x0:x1])
            if (x1 - x0) * (y1 - y0) < 0.6 * g.size:
                blacked = g.copy()
                blacked[max(0, y0 - 2) : y1 + 2, max(0, x0 - 2) : x1 + 2] = 0
                negs.append(blacked)
        negs += [_gray(b) for b in (negative_images or [])]
        if not frags:
            raise ParameterError("every mask is empty: no positive sample")
        if not negs:
            raise ParameterError("no negative image: pass negative_images")
        n_neg = int(self.n_negatives or self.n_positives)
        self.n_negative_images_ = len(negs)

        # positives
        fill = [_gray(b) for b in negative_images] if negative_images else negs
        pos = augment_positives(
            frags,
            fmasks,
            fill,
            int(self.n_positives),
            (ww, wh),
            margin=self.margin,
            rng=rng,
            **(self.augment or {}),
        )
        pii, psq = _haar.integral_batch(pos)
        _, pok = _haar.norm_factors(pii, psq)
        self.positives_ = pos
        self.flat_positives_ = int((~pok).sum())

        rects, weights = _haar.generate_features(ww, wh, self.mode)
        self._all_rects, self._all_weights = rects, weights
        self.n_features_total_ = len(rects)
        miner = _NegativeMiner(
            negs,
            (ww, wh),
            self.scale_factor,
            self.neg_step,
            rng,
            max_scale=self.neg_max_scale,
            flip=self.neg_flip,
        )
        self.n_negative_windows_ = miner.n_windows()

        self._stumps: list[list[tuple[int, float, float, float]]] = []  # global feature ids
        self._thresholds: list[float] = []
        self.report_: list[dict[str, Any]] = []
        self.stop_reason_ = f"reached n_stages={self.n_stages}"
        bar = tqdm(
            range(self.n_stages), desc="cascade stages", unit="stage", disable=not self.progress
        )
        for si in bar:
            ts = time.perf_counter()
            if self.max_training_time is not None and ts - t0 > self.max_training_time:
                self.stop_reason_ = f"time budget of {self.max_training_time:.0f} s used up"
                break
            casc = self._arrays(global_ids=True)
            passed = _haar.cascade_patches(pii, psq, *casc)
            pidx = np.flatnonzero(passed == casc[-1])
            if pidx.size < 10:
                self.stop_reason_ = f"only {pidx.size} positives pass the cascade"
                break
            deadline = None if self.max_training_time is None else t0 + self.max_training_time
            nwin, tried, n_pass = miner.mine(casc, n_neg, deadline)
            accept = n_pass / max(tried, 1)
            if miner.timed_out:
                self.stop_reason_ = (
                    f"time budget of {self.max_training_time:.0f} s used up while mining "
                    f"negatives for stage {si}"
                )
                break
            if nwin.shape[0] < max(10, min(50, n_neg // 4)) or accept < self.min_acceptance:
                self.stop_reason_ = (
                    f"negatives exhausted: {nwin.shape[0]} of {tried} windows pass "
                    f"(acceptance {accept:.2e})"
                )
                break
            stumps, thr, info = self._train_stage(pos[pidx], nwin, rng)
            self._stumps.append(stumps)
            self._thresholds.append(thr)
            info.update(
                stage=si,
                n_pos=int(pidx.size),
                n_neg=int(nwin.shape[0]),
                neg_windows_tried=int(tried),
                neg_acceptance=float(accept),
                seconds=round(time.perf_counter() - ts, 3),
            )
            self.report_.append(info)
            bar.set_postfix(
                weak=info["n_weak"],
                hit=f"{info['hit_rate']:.3f}",
                fa=f"{info['false_alarm']:.3f}",
                acc=f"{accept:.1e}",
            )
        bar.close()
        if not self._stumps:
            raise NoStageTrained(f"no stage could be trained: {self.stop_reason_}")
        self._compact()
        self.training_time_ = time.perf_counter() - t0
        del self._all_rects, self._all_weights
        return self

    def _train_stage(
        self, pos: np.ndarray, neg: np.ndarray, rng: np.random.Generator
    ) -> tuple[list[tuple[int, float, float, float]], float, dict[str, Any]]:
        """Gentle AdaBoost of one stage until its false-alarm target is met."""
        x = np.concatenate([pos, neg])
        npos, nneg = len(pos), len(neg)
        y = np.concatenate([np.ones(npos), -np.ones(nneg)])
        ii, sq = _haar.integral_batch(x)
        vnf, _ = _haar.norm_factors(ii, sq)
        nf = len(self._all_rects)
        k = min(int(self.max_features), nf)
        fidx = np.sort(rng.choice(nf, k, replace=False)) if k < nf else np.arange(nf)
        sample = np.sort(rng.choice(len(x), min(len(x), 2048), replace=False))
        bins = np.empty((k, len(x)), np.uint8)
        edges = np.empty((k, self.n_bins - 1), np.float32)
        n_edges = np.empty(k, np.int32)
        chunk = max(1, int(2.0e7 // max(len(x), 1)))
        for a in range(0, k, chunk):
            vals = _haar.feature_values(
                ii, vnf, self._all_rects, self._all_weights, fidx[a : a + chunk]
            )
            b, e, ne = _haar.bin_features(vals, sample, self.n_bins)
            bins[a : a + chunk], edges[a : a + chunk], n_edges[a : a + chunk] = b, e, ne
        w = np.where(y > 0, 0.5 / npos, 0.5 / nneg)
        score = np.zeros(len(x))
        active = np.arange(len(x), dtype=np.int64)
        stumps: list[tuple[int, float, float, float]] = []
        thr = np.float32(0.0)
        hit = fa = 1.0
        for _ in range(int(self.max_weak_per_stage)):
            gain, left, right, split = _haar.best_stumps(bins, n_edges, y, w, active)
            j = int(np.argmax(gain))
            if split[j] == 0:
                break
            t = np.float32(edges[j, split[j] - 1])
            lv, rv = np.float32(left[j]), np.float32(right[j])
            h = np.where(bins[j] < split[j], np.float64(lv), np.float64(rv))
            score += h
            w *= np.exp(-y * h)
            w /= w.sum()
            stumps.append((int(fidx[j]), float(t), float(lv), float(rv)))
            thr = self._stage_threshold(score[:npos])
            eff = float(np.float32(thr - _haar.THRESHOLD_EPS))
            hit = float(np.mean(score[:npos] >= eff))
            fa = float(np.mean(score[npos:] >= eff))
            if fa <= self.max_false_alarm:
                break
        info = {
            "n_weak": len(stumps),
            "hit_rate": hit,
            "false_alarm": fa,
            "threshold": float(thr),
            "n_features_tried": int(k),
        }
        return stumps, float(thr), info

    def _stage_threshold(self, pos_scores: np.ndarray) -> np.float32:
        """OpenCV's rule: the score of the ``(1 - min_hit_rate) * n``-th weakest positive,
        as a float32 whose detector form (``thr - 1e-5f``) still lets that positive pass."""
        srt = np.sort(pos_scores)
        i = int((1.0 - self.min_hit_rate) * len(srt))
        target = srt[i]
        thr = np.float32(target)
        while float(np.float32(thr - _haar.THRESHOLD_EPS)) > target:
            thr = np.nextafter(thr, np.float32(-np.inf))
        return thr

    def _compact(self) -> None:
        """Renumber the used features 0..K-1 and build the public ``stages_``."""
        used = sorted({s[0] for st in self._stumps for s in st})
        remap = {g: i for i, g in enumerate(used)}
        self.features_ = self._all_rects[used].copy()
        self.weights_ = self._all_weights[used].copy()
        self.stages_ = [
            ([Stump(remap[f], t, lv, rv) for f, t, lv, rv in st], thr)
            for st, thr in zip(self._stumps, self._thresholds, strict=True)
        ]
        del self._stumps, self._thresholds

    def _arrays(self, global_ids: bool = False) -> tuple:
        """The cascade as flat arrays for the numba kernels (detector-side thresholds)."""
        if global_ids:
            rects, weights = self._all_rects, self._all_weights
            stages = [(st, thr) for st, thr in zip(self._stumps, self._thresholds, strict=True)]
            flat = [s for st, _ in stages for s in st]
            feat = np.array([s[0] for s in flat], np.int32)
            thr = np.array([s[1] for s in flat], np.float32)
            lv = np.array([s[2] for s in flat], np.float32)
            rv = np.array([s[3] for s in flat], np.float32)
        else:
            rects, weights = self.features_, self.weights_
            stages = self.stages_
            flat = [s for st, _ in stages for s in st]
            feat = np.array([s.feature for s in flat], np.int32)
            thr = np.array([s.threshold for s in flat], np.float32)
            lv = np.array([s.left for s in flat], np.float32)
            rv = np.array([s.right for s in flat], np.float32)
        ends = np.cumsum([len(st) for st, _ in stages]).astype(np.int32)
        sthr = np.array(
            [np.float32(np.float32(t) - _haar.THRESHOLD_EPS) for _, t in stages], np.float32
        )
        return rects, weights, feat, thr, lv, rv, ends, sthr, len(stages)

    # ------------------------------------------------------------------ inference

    def _fitted(self) -> None:
        if not hasattr(self, "stages_"):
            raise ParameterError("this CascadeTrainer is not fitted yet: call fit() first")

    def stages_passed(self, windows: np.ndarray) -> np.ndarray:
        """Stages each window passes (``len(stages_)``: detected; -1: rejected as flat).

        Parameters
        ----------
        windows : (N, height, width) grey or (N, height, width, 3) RGB uint8 ndarray
        """
        self._fitted()
        w = np.asarray(windows)
        if w.ndim == 4:
            w = np.stack([_gray(v) for v in w])
        ww, wh = self.window
        if w.ndim != 3 or w.shape[1:] != (wh, ww) or w.dtype != np.uint8:
            raise ParameterError(f"windows must be (N, {wh}, {ww}) uint8, got {w.shape} {w.dtype}")
        ii, sq = _haar.integral_batch(np.ascontiguousarray(w))
        return _haar.cascade_patches(ii, sq, *self._arrays())

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """True where the whole cascade accepts the window (same rule as OpenCV)."""
        return self.stages_passed(windows) == len(self.stages_)

    def scan(self, image: np.ndarray, step: int = 2) -> np.ndarray:
        """(x, y) of the windows OpenCV's ``detectMultiScale`` accepts at scale 1.

        The Python twin of ``detectMultiScale(gray, minNeighbors=0, minSize=window,
        maxSize=window)``: the same grid (step 2 below scale 2) and the same shortcut (the
        column after a first-stage rejection is skipped), evaluated by this module's
        kernels instead of OpenCV's.
        """
        self._fitted()
        g = _gray(image)
        ww, wh = self.window
        ii, sq = _haar.integral_image(g)
        return _haar.opencv_scan(ii, sq, ww, wh, int(step), *self._arrays())

    def predict_grid(self, image: np.ndarray, step: int = 1) -> np.ndarray:
        """(x, y) of every window at scale 1 accepted by the cascade, on a ``step`` grid."""
        self._fitted()
        g = _gray(image)
        ww, wh = self.window
        ii, sq = _haar.integral_image(g)
        xs = np.arange(0, g.shape[1] - ww + 1, step, dtype=np.int32)
        ys = np.arange(0, g.shape[0] - wh + 1, step, dtype=np.int32)
        gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
        casc = self._arrays()
        res = _haar.cascade_positions(ii, sq, gx, gy, ww, wh, *casc)
        ok = res == casc[-1]
        return np.stack([gx[ok], gy[ok]], axis=1)

    # ------------------------------------------------------------------ export / OpenCV

    def to_xml_string(self) -> str:
        """The cascade in the XML format of ``opencv_traincascade`` (HAAR, BOOST, GAB)."""
        self._fitted()
        ww, wh = self.window

        def f(v: float) -> str:
            return repr(float(np.float32(v)))

        lines = [
            '<?xml version="1.0"?>',
            "<opencv_storage>",
            "<cascade>",
            "  <stageType>BOOST</stageType>",
            "  <featureType>HAAR</featureType>",
            f"  <height>{wh}</height>",
            f"  <width>{ww}</width>",
            "  <stageParams>",
            "    <boostType>GAB</boostType>",
            f"    <minHitRate>{float(self.min_hit_rate)!r}</minHitRate>",
            f"    <maxFalseAlarm>{float(self.max_false_alarm)!r}</maxFalseAlarm>",
            "    <weightTrimRate>1.</weightTrimRate>",
            "    <maxDepth>1</maxDepth>",
            f"    <maxWeakCount>{int(self.max_weak_per_stage)}</maxWeakCount></stageParams>",
            "  <featureParams>",
            "    <maxCatCount>0</maxCatCount>",
            "    <featSize>1</featSize>",
            f"    <mode>{escape(self.mode)}</mode></featureParams>",
            f"  <stageNum>{len(self.stages_)}</stageNum>",
            "  <stages>",
        ]
        for si, (stumps, thr) in enumerate(self.stages_):
            lines += [
                f"    <!-- stage {si} -->",
                "    <_>",
                f"      <maxWeakCount>{len(stumps)}</maxWeakCount>",
                f"      <stageThreshold>{f(thr)}</stageThreshold>",
                "      <weakClassifiers>",
            ]
            for s in stumps:
                lines += [
                    "        <_>",
                    "          <internalNodes>",
                    f"            0 -1 {s.feature} {f(s.threshold)}</internalNodes>",
                    "          <leafValues>",
                    f"            {f(s.left)} {f(s.right)}</leafValues></_>",
                ]
            lines[-1] += "</weakClassifiers></_>"
        lines[-1] += "</stages>"
        lines.append("  <features>")
        for r, wt in zip(self.features_, self.weights_, strict=True):
            lines += ["    <_>", "      <rects>"]
            for (x, y, w, h), v in zip(r, wt, strict=True):
                if v == 0:
                    continue
                lines += ["        <_>", f"          {x} {y} {w} {h} {float(v):.1f}</_>"]
            lines[-1] += "</rects>"
            lines += ["      <tilted>0</tilted></_>"]
        lines[-1] += "</features>"
        lines += ["</cascade>", "</opencv_storage>", ""]
        return "\n".join(lines)

    def to_xml(self, path: str | os.PathLike) -> Path:
        """Write the cascade XML; returns the path. ``xml_size_`` is set to its bytes."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        text = self.to_xml_string()
        p.write_text(text, encoding="ascii")
        self.xml_size_ = p.stat().st_size
        return p

    def detector(self) -> cv2.CascadeClassifier:
        """A ``cv2.CascadeClassifier`` running this cascade (loaded from its XML)."""
        import tempfile

        self._fitted()
        cached = getattr(self, "_cv_detector", None)
        if cached is not None:
            return cached
        with tempfile.TemporaryDirectory() as d:
            path = self.to_xml(Path(d) / "cascade.xml")
            det = cv2.CascadeClassifier(str(path))
        if det.empty():
            raise RuntimeError("OpenCV could not load the exported cascade")
        self._cv_detector = det
        return det

    def detect(
        self,
        image: np.ndarray,
        scale_factor: float = 1.1,
        min_neighbors: int = 3,
        min_size: tuple[int, int] | None = None,
        max_size: tuple[int, int] | None = None,
    ) -> list[tuple[int, int, int, int]]:
        """Detect the object in an RGB or grey image with ``cv2.CascadeClassifier``.

        Returns
        -------
        list of (x, y, w, h)
        """
        g = _gray(image)
        kw: dict[str, Any] = {"scaleFactor": scale_factor, "minNeighbors": min_neighbors}
        if min_size is not None:
            kw["minSize"] = tuple(min_size)
        if max_size is not None:
            kw["maxSize"] = tuple(max_size)
        r = self.detector().detectMultiScale(g, **kw)
        return [tuple(int(v) for v in b) for b in np.asarray(r).reshape(-1, 4)]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_cv_detector", None)
        return state

    def summary(self) -> dict[str, Any]:
        """Training time, size and per-stage figures as a plain dict."""
        self._fitted()
        size = getattr(self, "xml_size_", None) or len(self.to_xml_string().encode())
        return {
            "window": list(self.window),
            "stages": len(self.stages_),
            "weak_classifiers": sum(len(s) for s, _ in self.stages_),
            "features_used": int(len(self.features_)),
            "features_total": int(self.n_features_total_),
            "training_time_s": round(self.training_time_, 2),
            "xml_bytes": int(size),
            "stop_reason": self.stop_reason_,
            "stages_report": self.report_,
        }


def truncate_cascade(xml: str | bytes, n_stages: int) -> str:
    """The cascade of OpenCV XML ``xml`` (``opencv_traincascade``'s format, as
    :meth:`CascadeTrainer.to_xml_string` writes it) cut to its first ``n_stages`` stages
    (unchanged when it has no more).

    A cascade's stages are trained in turn, each on what the earlier ones let through, so
    its first ``n_stages`` are exactly the cascade that training would have stopped with
    there: fewer stages find more of the object and more of everything else. One training
    thus gives every operating point down the cascade.

    Raises
    ------
    ParameterError
        When ``xml`` is not a stage-based cascade, or ``n_stages`` is below 1.
    """
    import xml.etree.ElementTree as ET

    text = xml.decode("utf-8", "replace") if isinstance(xml, bytes) else str(xml)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ParameterError(f"not a cascade XML: {exc}") from None
    casc = root.find("cascade")
    stages = None if casc is None else casc.find("stages")
    count = None if casc is None else casc.find("stageNum")
    if stages is None or count is None:
        raise ParameterError("not a cascade XML: no <cascade> with <stageNum> and <stages>")
    n_stages = check_int(n_stages, "n_stages", 1)
    for st in list(stages)[n_stages:]:
        stages.remove(st)
    count.text = str(n_stages)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def boost_stumps(
    values: np.ndarray, y: np.ndarray, n_rounds: int, n_bins: int = 256
) -> tuple[list[Stump], np.ndarray]:
    """Gentle AdaBoost of decision stumps on plain feature values (the stage learner).

    Parameters
    ----------
    values : (K, N) float32 ndarray
        K features of N samples.
    y : (N,) ndarray
        Labels in {-1, +1} (or {0, 1}).
    n_rounds : int
    n_bins : int

    Returns
    -------
    stumps : list of Stump
        ``feature`` indexes the rows of ``values``.
    errors : (n_rounds,) float64 ndarray
        Training error of ``sign(sum of stumps)`` after each round.
    """
    v = np.ascontiguousarray(values, np.float32)
    yy = np.where(np.asarray(y) > 0, 1.0, -1.0)
    n = v.shape[1]
    sample = np.arange(n) if n <= 4096 else np.random.default_rng(0).choice(n, 4096, False)
    bins, edges, n_edges = _haar.bin_features(v, np.sort(sample), n_bins)
    npos, nneg = max((yy > 0).sum(), 1), max((yy < 0).sum(), 1)
    w = np.where(yy > 0, 0.5 / npos, 0.5 / nneg)
    active = np.arange(n, dtype=np.int64)
    score = np.zeros(n)
    stumps: list[Stump] = []
    errors = []
    for _ in range(n_rounds):
        gain, left, right, split = _haar.best_stumps(bins, n_edges, yy, w, active)
        j = int(np.argmax(gain))
        if split[j] == 0:
            break
        lv, rv = np.float32(left[j]), np.float32(right[j])
        h = np.where(bins[j] < split[j], np.float64(lv), np.float64(rv))
        score += h
        w *= np.exp(-yy * h)
        w /= w.sum()
        stumps.append(Stump(j, float(edges[j, split[j] - 1]), float(lv), float(rv)))
        errors.append(float(np.mean(np.where(score >= 0, 1.0, -1.0) != yy)))
    return stumps, np.asarray(errors)


def train_cascade(
    fragments: list[np.ndarray],
    masks: list[np.ndarray | None] | None,
    negatives: list[np.ndarray] | None,
    **params: Any,
) -> CascadeTrainer:
    """Train a :class:`CascadeTrainer` with ``params`` on one group's fragments."""
    return CascadeTrainer(**params).fit(fragments, masks, negatives)


# --------------------------------------------------------------------------- benchmark

COIL_DIR = shared_data("coil100")
SALIENCY_DIR = shared_data("saliency")


def coil_view(path: str | os.PathLike, threshold: int = 25) -> tuple[np.ndarray, np.ndarray]:
    """A COIL-100 view as (RGB image, object mask): the largest non-black component."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ParameterError(f"{path}: cannot read the image")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    m = (rgb.max(axis=2) > threshold).astype(np.uint8)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, lab, st, _ = cv2.connectedComponentsWithStats(m)
    if n < 2:
        return rgb, np.zeros(m.shape, bool)
    return rgb, lab == 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))


def composite(
    obj: np.ndarray, mask: np.ndarray, background: np.ndarray, x: int, y: int, size: int
) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """Paste an object (cut by its mask, larger side scaled to ``size``) at (x, y).

    Returns the new image and the object's (x0, y0, x1, y1) bounding box in it.
    """
    x0, y0, x1, y1 = _bbox(mask)  # type: ignore[misc]
    o = obj[y0:y1, x0:x1].astype(np.float32)
    a = mask[y0:y1, x0:x1].astype(np.float32)
    s = size / max(o.shape[:2])
    nw, nh = max(1, round(o.shape[1] * s)), max(1, round(o.shape[0] * s))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    o = cv2.resize(o, (nw, nh), interpolation=interp)
    a = cv2.resize(a, (nw, nh), interpolation=interp)
    out = background.astype(np.float32).copy()
    h, w = out.shape[:2]
    nw, nh = min(nw, w - x), min(nh, h - y)
    o, a = o[:nh, :nw], a[:nh, :nw]
    a3 = a[..., None] if out.ndim == 3 else a
    if out.ndim == 2 and o.ndim == 3:
        o = cv2.cvtColor(o, cv2.COLOR_RGB2GRAY)
    out[y : y + nh, x : x + nw] = a3 * o + (1 - a3) * out[y : y + nh, x : x + nw]
    box = _bbox(a > 0.5) or (0, 0, nw, nh)
    bx0, by0, bx1, by1 = box
    return np.clip(np.rint(out), 0, 255).astype(np.uint8), (x + bx0, y + by0, x + bx1, y + by1)


def iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Intersection over union of two (x, y, w, h) rectangles."""
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def windows_scanned(
    shape: tuple[int, int],
    window: tuple[int, int],
    scale_factor: float,
    min_size: tuple[int, int] | None = None,
) -> int:
    """Windows ``detectMultiScale`` examines in an image (its scale list and grid)."""
    h, w = shape[:2]
    ww, wh = window
    mn = min_size or window
    tot = 0
    factor = 1.0
    while True:
        sw, sh = round(w / factor), round(h / factor)
        pw, ph = sw - ww, sh - wh
        if pw <= 0 or ph <= 0:
            break
        if round(ww * factor) >= mn[0] and round(wh * factor) >= mn[1]:
            step = 1 if factor > 2 else 2
            tot += -(-pw // step) * -(-ph // step)
        factor *= scale_factor
    return tot


def _load_rgb(path: Path, max_side: int | None = None) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ParameterError(f"{path}: cannot read the image")
    if max_side and max(bgr.shape[:2]) > max_side:
        s = max_side / max(bgr.shape[:2])
        bgr = cv2.resize(bgr, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _salient_blacked(path: Path, mask_dir: Path, max_side: int | None) -> np.ndarray:
    img = _load_rgb(path, max_side)
    m = cv2.imread(str(mask_dir / (path.stem + ".png")), cv2.IMREAD_GRAYSCALE)
    if m is not None:
        m = cv2.resize(m, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
        m = cv2.dilate((m > 127).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        img = img.copy()
        img[m] = 0
    return img


def evaluate_detector(
    trainer: CascadeTrainer,
    views: list[tuple[np.ndarray, np.ndarray]],
    backgrounds: list[np.ndarray],
    clean_backgrounds: list[np.ndarray],
    *,
    composites_per_view: int = 4,
    size_range: tuple[int, int] = (48, 128),
    scale_factor: float = 1.1,
    min_neighbors: int = 3,
    iou_threshold: float = 0.5,
    rng: np.random.Generator | None = None,
    neighbour_sweep: tuple[int, ...] = (3, 5, 8, 12, 16),
) -> dict[str, Any]:
    """Detection rate on views composited on backgrounds; false positives on clean ones.

    A composite counts as detected when a detection overlaps the object's expected
    window (:func:`object_window`) with IoU >= ``iou_threshold``; every other detection
    is a false positive. On the clean backgrounds every detection is a false positive:
    per image (images with at least one) and per window (raw accepted windows, before
    grouping, over the windows ``detectMultiScale`` examines).

    ``operating_points`` gives the detection rate and the share of clean images with a
    false positive for each neighbour threshold of ``neighbour_sweep``: the raw windows
    grouped as ``detectMultiScale`` groups them (``cv2.groupRectangles``, eps 0.2).
    """
    rng = np.random.default_rng(1) if rng is None else rng
    ww, wh = trainer.window
    hits = n = fp_comp = 0
    t_detect = 0.0
    n_detect_calls = 0
    sweep_hits = dict.fromkeys(neighbour_sweep, 0)
    sweep_fp = dict.fromkeys(neighbour_sweep, 0)
    det = trainer.detector()
    for obj, mask in views:
        for _ in range(composites_per_view):
            bg = backgrounds[int(rng.integers(len(backgrounds)))]
            h, w = bg.shape[:2]
            size = int(rng.integers(size_range[0], min(size_range[1], h - 2, w - 2) + 1))
            x = int(rng.integers(0, w - size))
            y = int(rng.integers(0, h - size))
            img, box = composite(obj, mask, bg, x, y, size)
            expected = object_window(box, trainer.window, trainer.margin)
            t = time.perf_counter()
            dets = trainer.detect(img, scale_factor=scale_factor, min_neighbors=min_neighbors)
            t_detect += time.perf_counter() - t
            n_detect_calls += 1
            ok = [iou(d, expected) >= iou_threshold for d in dets]
            n += 1
            hits += any(ok)
            fp_comp += sum(not o for o in ok)
            raw_c = det.detectMultiScale(_gray(img), scaleFactor=scale_factor, minNeighbors=0)
            for k in neighbour_sweep:
                sweep_hits[k] += any(iou(d, expected) >= iou_threshold
                                     for d in _grouped(raw_c, k))
    img_fp = raw = scanned = grouped = 0
    for bg in clean_backgrounds:
        g = _gray(bg)
        t = time.perf_counter()
        dets = det.detectMultiScale(g, scaleFactor=scale_factor, minNeighbors=min_neighbors)
        t_detect += time.perf_counter() - t
        n_detect_calls += 1
        k = len(np.asarray(dets).reshape(-1, 4))
        grouped += k
        img_fp += k > 0
        r = det.detectMultiScale(g, scaleFactor=scale_factor, minNeighbors=0)
        raw += len(np.asarray(r).reshape(-1, 4))
        scanned += windows_scanned(g.shape, (ww, wh), scale_factor)
        for kk in neighbour_sweep:
            sweep_fp[kk] += len(_grouped(r, kk)) > 0
    return {
        "operating_points": [
            {"min_neighbors": k, "detection_rate": sweep_hits[k] / max(n, 1),
             "fp_image_rate": sweep_fp[k] / max(len(clean_backgrounds), 1)}
            for k in neighbour_sweep
        ],
        "composites": n,
        "detection_rate": hits / max(n, 1),
        "false_positives_per_composite": fp_comp / max(n, 1),
        "clean_backgrounds": len(clean_backgrounds),
        "fp_image_rate": img_fp / max(len(clean_backgrounds), 1),
        "fp_per_image": grouped / max(len(clean_backgrounds), 1),
        "fp_window_rate": raw / max(scanned, 1),
        "windows_scanned": scanned,
        "ms_per_image": 1000.0 * t_detect / max(n_detect_calls, 1),
    }


def _grouped(raw, min_neighbors: int) -> list[tuple[int, ...]]:
    """Raw windows grouped as ``detectMultiScale`` does for ``min_neighbors``."""
    rects = [tuple(int(v) for v in b) for b in np.asarray(raw).reshape(-1, 4)]
    if not rects:
        return []
    out, _ = cv2.groupRectangles(rects, int(min_neighbors), 0.2)
    return [tuple(int(v) for v in b) for b in np.asarray(out).reshape(-1, 4)]


def run_cascade_benchmark(
    out_dir: str | os.PathLike = "bench/results",
    objects: tuple[int, ...] = (26,),
    *,
    window: tuple[int, int] = (24, 24),
    n_positives: int = 2000,
    n_stages: int = 20,
    max_training_time: float | None = 600.0,
    neg_max_scale: float = 1.0,
    n_negative_images: int = 300,
    n_clean_backgrounds: int = 100,
    composites_per_view: int = 4,
    max_side: int = 320,
    random_state: int = 0,
    progress: bool = True,
    save_xml: bool = False,
    **trainer_params: Any,
) -> dict[str, Any]:
    """Train a cascade per COIL-100 object and measure it; writes ``cascade.md`` + XMLs.

    Protocol: the 18 views at 0, 20, ..., 340 degrees train (fragments cut by their
    masks); the 18 views at 10, 30, ..., 350 degrees are held out. Negatives: ECSSD
    photographs with their salient region (ground-truth mask, dilated) painted black.
    Test: each held-out view composited ``composites_per_view`` times at a random place
    and size (48-128 px) on SOD photographs (never seen in training); false positives on
    other SOD photographs without the object. Detection with ``detectMultiScale``
    (scale factor 1.1, 3 neighbours).

    Parameters
    ----------
    out_dir : path
        Where ``cascade.md`` and ``cascade.json`` go (and ``cascade_obj<N>.xml`` when
        ``save_xml``).
    objects : tuple of int
        COIL-100 object numbers.

    Returns
    -------
    dict
        Per-object figures and their means.
    """
    import json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ecssd = sorted((SALIENCY_DIR / "ECSSD" / "images").glob("*.jpg"))[:n_negative_images]
    negatives = [_salient_blacked(p, SALIENCY_DIR / "ECSSD" / "masks", max_side) for p in ecssd]
    sod = sorted((SALIENCY_DIR / "SOD" / "images").glob("*.jpg"))
    rng = np.random.default_rng(random_state)
    order = rng.permutation(len(sod))
    comp_bgs = [_load_rgb(sod[i], max_side) for i in order[n_clean_backgrounds:]]
    clean_bgs = [_load_rgb(sod[i], max_side) for i in order[:n_clean_backgrounds]]
    rows = []
    for obj in objects:
        train = [coil_view(COIL_DIR / f"obj{obj}__{a}.png") for a in range(0, 360, 20)]
        test = [coil_view(COIL_DIR / f"obj{obj}__{a}.png") for a in range(10, 360, 20)]
        params = dict(
            window=window,
            n_positives=n_positives,
            n_stages=n_stages,
            max_training_time=max_training_time,
            neg_max_scale=neg_max_scale,
            random_state=random_state,
            progress=progress,
        )
        params.update(trainer_params)
        tr = CascadeTrainer(**params).fit([v for v, _ in train], [m for _, m in train], negatives)
        if save_xml:
            xml_name = tr.to_xml(out / f"cascade_obj{obj}.xml").name
        else:
            import tempfile

            with tempfile.TemporaryDirectory() as d:
                tr.to_xml(Path(d) / "cascade.xml")  # sets xml_size_
            xml_name = None
        ev = evaluate_detector(
            tr,
            test,
            comp_bgs,
            clean_bgs,
            composites_per_view=composites_per_view,
            rng=np.random.default_rng(random_state + obj),
        )
        summ = tr.summary()
        rows.append(
            {
                "object": obj,
                "xml": xml_name,
                **ev,
                **{k: v for k, v in summ.items() if k != "stages_report"},
                "stages_report": summ["stages_report"],
            }
        )
    keys = (
        "detection_rate",
        "fp_image_rate",
        "fp_window_rate",
        "fp_per_image",
        "false_positives_per_composite",
        "training_time_s",
        "xml_bytes",
        "ms_per_image",
    )
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    result = {
        "objects": rows,
        "mean": mean,
        "protocol": {
            "window": list(window),
            "n_positives": n_positives,
            "n_stages": n_stages,
            "max_training_time": max_training_time,
            "neg_max_scale": neg_max_scale,
            "negative_images": len(negatives),
            "composite_backgrounds": len(comp_bgs),
            "clean_backgrounds": len(clean_bgs),
            "composites_per_view": composites_per_view,
            "max_side": max_side,
            **trainer_params,
        },
    }
    (out / "cascade.json").write_text(json.dumps(result, indent=2, default=float))
    (out / "cascade.md").write_text(_benchmark_markdown(result))
    return result


def _benchmark_markdown(res: dict[str, Any]) -> str:
    p = res["protocol"]
    lines = [
        "# Viola-Jones cascade detector (thesis 3.5.2.2)",
        "",
        "Trainer: `curiosa.detectors.cascade` (written here: Haar BASIC features, Gentle",
        "AdaBoost stumps, attentional cascade with bootstrapped negatives), exported to",
        "OpenCV's cascade XML and run by `cv2.CascadeClassifier.detectMultiScale`",
        "(scale factor 1.1, 3 neighbours).",
        "",
        *textwrap.wrap(
            "Protocol: COIL-100 objects, views 0, 20, ..., 340 deg train (cut out by their "
            "masks), views 10, 30, ..., 350 deg held out; "
            f"{p['n_positives']} augmented positives of {p['window'][0]}x{p['window'][1]}, "
            f"at most {p['n_stages']} stages or {p['max_training_time']} s of training; "
            f"negatives mined from {p['negative_images']} ECSSD photographs with their "
            "salient region painted black (and their mirror images), at scales <= "
            f"{p['neg_max_scale']}. Test: every held-out view composited "
            f"{p['composites_per_view']} times (random place, larger side 48-128 px) on "
            f"{p['composite_backgrounds']} SOD photographs never used in training; a hit is "
            "a detection with IoU >= 0.5 with the object's expected window. False "
            f"positives: {p['clean_backgrounds']} other SOD photographs without the object "
            f"(all photographs reduced to a longer side <= {p['max_side']} px). Machine: 2 "
            "cores shared with other jobs (training times are wall-clock under that load).",
            90,
        ),
        "",
        "| object | detection | FP images | FP / image | FP windows | FP / composite | "
        "stages | weak | train s | XML bytes | ms / image |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["objects"]:
        lines.append(
            f"| obj{r['object']} | {100 * r['detection_rate']:.1f} % | "
            f"{100 * r['fp_image_rate']:.1f} % | {r['fp_per_image']:.2f} | "
            f"{100 * r['fp_window_rate']:.5f} % | {r['false_positives_per_composite']:.2f} | "
            f"{r['stages']} | {r['weak_classifiers']} | {r['training_time_s']:.0f} | "
            f"{r['xml_bytes']} | {r['ms_per_image']:.1f} |"
        )
    m = res["mean"]
    lines += [
        f"| **mean** | **{100 * m['detection_rate']:.1f} %** | {100 * m['fp_image_rate']:.1f} % | "
        f"{m['fp_per_image']:.2f} | {100 * m['fp_window_rate']:.5f} % | "
        f"{m['false_positives_per_composite']:.2f} | | | {m['training_time_s']:.0f} | "
        f"{m['xml_bytes']:.0f} | {m['ms_per_image']:.1f} |",
        "",
        "Thesis (Ramik 2012, 3.5.2.2 / 3.7.2): 81.3 % detection, about 0.5 % false "
        "positives, slow to train (offline).",
        "",
    ]
    ops = [r.get("operating_points") for r in res["objects"]]
    if all(ops):
        ks = [o["min_neighbors"] for o in ops[0]]
        lines += [
            "## Operating points (neighbours needed to keep a detection)",
            "",
            "Same detections grouped with a higher neighbour threshold "
            "(`cv2.groupRectangles`, as `detectMultiScale` groups): detection / share of "
            "clean photographs with a false positive.",
            "",
            "| min neighbours | " + " | ".join(f"obj{r['object']}" for r in res["objects"])
            + " | mean |",
            "|---" * (len(res["objects"]) + 2) + "|",
        ]
        for i, k in enumerate(ks):
            cells = [f"{100 * o[i]['detection_rate']:.1f} / {100 * o[i]['fp_image_rate']:.0f} %"
                     for o in ops]
            md = float(np.mean([o[i]["detection_rate"] for o in ops]))
            mf = float(np.mean([o[i]["fp_image_rate"] for o in ops]))
            lines.append(f"| {k} | " + " | ".join(cells)
                         + f" | **{100 * md:.1f} / {100 * mf:.1f} %** |")
        lines.append("")
    lines += [
        "Columns: *FP images* = share of clean photographs with at least one detection;",
        "*FP windows* = accepted windows before grouping / windows examined;",
        "*FP / composite* = detections not on the object in the test composites.",
        "",
    ]
    for r in res["objects"]:
        lines += [
            f"## obj{r['object']}: stages",
            "",
            f"Stop: {r['stop_reason']}. Features: {r['features_used']} used of "
            f"{r['features_total']}.",
            "",
            "| stage | weak | hit rate | false alarm | positives | negatives | "
            "neg. windows reaching it | s |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for s in r["stages_report"]:
            lines.append(
                f"| {s['stage']} | {s['n_weak']} | {s['hit_rate']:.4f} | "
                f"{s['false_alarm']:.3f} | {s['n_pos']} | {s['n_neg']} | "
                f"{s['neg_acceptance']:.2e} | {s['seconds']:.1f} |"
            )
        lines.append("")
    return "\n".join(lines)
