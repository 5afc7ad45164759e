"""Salient object extraction (thesis §3.4.2, Eq. 11; spec §4).

The image is segmented; every segment whose saliency is high enough (and, in the
thesis configuration, varied enough) is kept; the kept segments' connected components
larger than ``min_area`` of the image are the salient objects, several per image when
several stand out. Each object becomes a :class:`Fragment`.

With ``split`` > 0 (the ``robot`` presets), a component is first cut into the objects it
joins when a higher threshold on its segments' saliency makes it fall apart into several
large parts (:func:`_split`): in cluttered views a salient object often touches another
one or a salient stretch of background, and the adaptive threshold then returns them as
one fragment.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numba
import numpy as np

from ._validate import MIN_SIDE, as_rgb_image, check_p
from .color import sirgb_and_saturation
from .config import PerceptionConfig, resolve_config
from .saliency import saliency_from_channels
from .segmentation import segment_channels

# A map whose maximum stays below this (on [0, 1]) holds only noise.
_NOTHING_STANDS_OUT = 0.05


@dataclass
class Fragment:
    """One salient object cut out of an image.

    Attributes
    ----------
    mask : (H, W) bool ndarray
        The object's pixels in the source image.
    bbox : tuple of int
        ``(x, y, w, h)`` of the mask's bounding box.
    area : int
        Number of pixels in the mask.
    mean_saliency : float
        Mean of the saliency map over the mask, in [0, 1].
    segments : list of int
        Labels (in the segmentation) of the segments that make up the object.
    image : (H, W, 3) uint8 ndarray
        The source image (a reference, not a copy).
    """

    mask: np.ndarray
    bbox: tuple[int, int, int, int]
    area: int
    mean_saliency: float
    segments: list[int] = field(default_factory=list)
    image: np.ndarray | None = field(default=None, repr=False)

    def crop(self, masked: bool = True, background: int = 0) -> np.ndarray:
        """The object's bounding box cut from the source image.

        Parameters
        ----------
        masked : bool
            Paint pixels outside the object with ``background`` (the cut-out the thesis
            learns from); False returns the plain rectangle.
        background : int in [0, 255]

        Returns
        -------
        (h, w, 3) uint8 ndarray
        """
        if self.image is None:
            raise ValueError("this fragment has no source image attached")
        x, y, w, h = self.bbox
        out = self.image[y : y + h, x : x + w].copy()
        if masked:
            out[~self.mask[y : y + h, x : x + w]] = background
        return out

    def crop_mask(self) -> np.ndarray:
        """The mask inside the bounding box, (h, w) bool."""
        x, y, w, h = self.bbox
        return self.mask[y : y + h, x : x + w].copy()

    def to_dict(self) -> dict:
        """JSON-ready summary (no pixel data)."""
        return {
            "bbox": [int(v) for v in self.bbox],
            "area": int(self.area),
            "mean_saliency": round(float(self.mean_saliency), 4),
            "segments": len(self.segments),
        }


@dataclass
class Extraction:
    """Everything :func:`extract` computed for one image (for reports and debugging).

    Attributes
    ----------
    fragments : list of Fragment
    saliency : (H, W) float32 in [0, 1]
        Final saliency map (Eq. 6).
    labels : (H, W) int32
        Segmentation.
    selected : (H, W) bool
        Union of the segments kept by Eq. 11 (before the area filter).
    global_map, local_map : (H, W) float32
        M (Eq. 3, 0–255) and D (Eq. 5, 0–2).
    p : float
        The attention scale used.
    """

    fragments: list[Fragment]
    saliency: np.ndarray
    labels: np.ndarray
    selected: np.ndarray
    global_map: np.ndarray
    local_map: np.ndarray
    p: float


@numba.njit(cache=True, nogil=True)
def _segment_stats(labels, sal, nlab):
    cnt = np.zeros(nlab, np.float64)
    s1 = np.zeros(nlab, np.float64)
    s2 = np.zeros(nlab, np.float64)
    h, w = labels.shape
    for y in range(h):
        for x in range(w):
            k = labels[y, x]
            v = sal[y, x]
            cnt[k] += 1.0
            s1[k] += v
            s2[k] += v * v
    mean = s1 / np.maximum(cnt, 1.0)
    var = s2 / np.maximum(cnt, 1.0) - mean * mean
    return cnt, mean, np.maximum(var, 0.0)


def select_segments(labels: np.ndarray, sal: np.ndarray, cfg: PerceptionConfig) -> np.ndarray:
    """Eq. 11: boolean per segment label, True where the segment is salient."""
    nlab = int(labels.max()) + 1
    _, mean, var = _segment_stats(labels, sal, nlab)
    if cfg.threshold == "absolute":
        keep = mean > cfg.t_s
    else:
        keep = mean > cfg.t_s * float(sal.mean())
    if cfg.t_var > 0:
        keep &= var * (255.0**2) > cfg.t_var
    if cfg.border_cut < 1.0:
        keep &= _border_fraction(labels, nlab) <= cfg.border_cut
    return keep


def _border_fraction(labels: np.ndarray, nlab: int) -> np.ndarray:
    """Fraction of each segment's pixels inside the image's border frame."""
    from .saliency import border_band

    h, w = labels.shape
    b = border_band((h, w))
    total = np.bincount(labels.ravel(), minlength=nlab).astype(np.float64)
    edge = (
        np.bincount(labels[:b].ravel(), minlength=nlab)
        + np.bincount(labels[h - b :].ravel(), minlength=nlab)
        + np.bincount(labels[b : h - b, :b].ravel(), minlength=nlab)
        + np.bincount(labels[b : h - b, w - b :].ravel(), minlength=nlab)
    )
    return edge / np.maximum(total, 1.0)


def _components(mask: np.ndarray, min_px: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """8-connected components of ``mask``, their stats, and the ids of those larger than
    ``min_px``."""
    n, comp, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    return comp, stats, [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] > min_px]


def _split(m: np.ndarray, lab: np.ndarray, seg_mean: np.ndarray, step: float,
           min_px: float) -> list[np.ndarray]:
    """Split one component (``m``, bool, over the label crop ``lab``) into the objects it
    joins.

    The threshold on the segments' mean saliency is raised from the component's least
    salient segment in steps of ``step``; at the first level where two or more parts
    larger than ``min_px`` stand apart, the component is cut: every pixel of it goes to
    the nearest part (so the less salient rims and bridges are shared out, not dropped)
    and each part is split in turn. A component that never falls apart is one object.
    """
    out, stack = [], [m]
    means = seg_mean[lab]  # every piece is a part of the same crop
    while stack:
        m = stack.pop()
        vals = np.unique(means[m])
        t, top = max(float(vals[0]), 1e-3), float(vals[-1])
        parts: list[int] = []
        comp = None
        seen = -np.inf  # the last level whose parts were counted
        while t * step < top:
            t *= step
            if not ((vals > seen) & (vals <= t)).any():
                continue  # no segment dropped out since `seen`: the parts are unchanged
            seen = t
            comp, _, parts = _components(m & (means > t), min_px)
            if len(parts) != 1:
                break
        if len(parts) < 2:
            out.append(m)
            continue
        seeds = np.zeros(m.shape, np.int32)
        for r, k in enumerate(parts, 1):
            seeds[comp == k] = r
        free = (seeds == 0).view(np.uint8)
        # nearest seed pixel of every pixel; its seed id is the part the pixel joins
        _, near = cv2.distanceTransformWithLabels(free, cv2.DIST_L2, 5,
                                                  labelType=cv2.DIST_LABEL_PIXEL)
        ids = np.zeros(int(near.max()) + 1, np.int32)
        ids[near[free == 0]] = seeds[free == 0]
        grown = np.where(m, ids[near], 0)
        stack.extend(grown == r for r in range(1, len(parts) + 1))
    return out


def _fragments_from_selection(image, labels, sal, keep, cfg) -> tuple[list[Fragment], np.ndarray]:
    selected = keep[labels]
    h, w = labels.shape
    if not selected.any():
        return [], selected
    min_px = max(1.0, cfg.min_area * h * w)
    comp, stats, big = _components(selected, min_px)
    seg_mean = None
    if cfg.split > 0:
        _, seg_mean, _ = _segment_stats(labels, sal, int(labels.max()) + 1)
    frags: list[Fragment] = []
    for k in big:
        x0, y0 = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        sub = comp[y0 : y0 + bh, x0 : x0 + bw] == k
        lab = labels[y0 : y0 + bh, x0 : x0 + bw]
        pieces = [sub] if seg_mean is None else _split(sub, lab, seg_mean, cfg.split, min_px)
        for piece in pieces:
            py, px = np.nonzero(piece)
            y, x = y0 + int(py.min()), x0 + int(px.min())
            ph, pw = int(py.max() - py.min()) + 1, int(px.max() - px.min()) + 1
            mask = np.zeros((h, w), bool)
            mask[y0 + py, x0 + px] = True
            crop = mask[y : y + ph, x : x + pw]
            frags.append(
                Fragment(
                    mask=mask,
                    bbox=(x, y, pw, ph),
                    area=int(py.size),
                    mean_saliency=float(sal[y : y + ph, x : x + pw][crop].mean()),
                    segments=np.unique(labels[y : y + ph, x : x + pw][crop]).tolist(),
                    image=image,
                )
            )
    frags.sort(key=lambda f: f.mean_saliency * f.area, reverse=True)
    return frags, selected


def extract(
    image: np.ndarray,
    p: float | None = 0.4,
    *,
    config: str | PerceptionConfig = "default",
    **params,
) -> Extraction:
    """Run the whole pipeline and return every intermediate result.

    Same parameters as :func:`extract_objects`; returns an :class:`Extraction`.
    """
    cfg = resolve_config(config, **params)
    img = as_rgb_image(image)
    theta, phi, lum, sat = sirgb_and_saturation(img)
    if p is None:
        from .attention import estimate_p

        p = estimate_p(img, config=cfg, channels=(theta, phi, lum))
    p = check_p(p)
    sal, m, d = saliency_from_channels(theta, phi, lum, sat, p, cfg)
    labels = segment_channels(theta, phi, lum, cfg)
    if min(img.shape[:2]) <= MIN_SIDE or float(sal.max()) < _NOTHING_STANDS_OUT:
        # Too small to hold an object of 1 % area with surround, or nothing stands out.
        return Extraction([], sal, labels, np.zeros(labels.shape, bool), m, d, p)
    keep = select_segments(labels, sal, cfg)
    frags, selected = _fragments_from_selection(img, labels, sal, keep, cfg)
    return Extraction(frags, sal, labels, selected, m, d, p)


def extract_objects(
    image: np.ndarray,
    p: float | None = 0.4,
    *,
    config: str | PerceptionConfig = "default",
    **params,
) -> list[Fragment]:
    """Find every salient object in an image (thesis §3.4).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    p : float in (0, 1] or None, default 0.4
        Visual attention scale. None lets the learned attention-scale estimator
        (thesis §3.6) choose it per image when it is installed.
    config : {"default", "thesis"} or PerceptionConfig
        Parameter set (see :mod:`curiosa.config`).
    **params
        Overrides of single parameters (``delta``, ``t_s``, ``min_area`` ...).

    Returns
    -------
    list of Fragment
        Most salient first (by mean saliency times area). Empty when nothing stands out
        (uniform, all-black or tiny images).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((240, 320, 3), 120, np.uint8)
    >>> yy, xx = np.mgrid[:240, :320]
    >>> img[(yy - 120) ** 2 + (xx - 160) ** 2 < 40 ** 2] = (230, 20, 20)
    >>> [f.bbox for f in extract_objects(img)]
    [(121, 81, 79, 79)]
    """
    return extract(image, p, config=config, **params).fragments
