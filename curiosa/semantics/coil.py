"""Colour words on COIL-100 (thesis §4.6.1; spec §9): features, protocol, experiments.

Features of one object (an *observation*): every view is segmented with
:func:`curiosa.segment` (``delta = 12``, a = 0.1, b = 0.4, c = 0.8, region compare,
pinned in :data:`COLOUR_SEGMENTATION`: a coarser delta merges the black camouflage of the
tank, obj37, into its white); each segment gives its mean colour, converted to CIELAB
(D65), and its area. **Background rule**: the black turntable is not part of the object,
so a segment is dropped when it touches the image border *and* is near-black
(``L* < 20`` and chroma ``C*ab < 12``); dark parts of the object inside the image (black
print, the camouflage) are kept. Segments under ``min_area`` of the object's pixels are
dropped (noise). The segments of all views used are then pooled and merged greedily,
largest first, into colour clusters no wider than ``merge`` (area-weighted means):
these clusters are the observation's features, their area shares its weights.

Two feature sets (:data:`COIL_FEATURES`):

- ``"thesis"``: the above in CIELAB, one weight per cluster (its area over all views);
- ``"default"`` (issue 5): colours in the *shading-normalised* space of
  :func:`feature_space` (the shaded side of a coloured object keeps its chromaticity),
  the turntable seen through holes dropped too (``holes``), and each cluster's area kept
  *per view* (weights ``(n, views)``), so that the learner can describe every view on
  its own and say the words of the majority of views
  (:class:`~.classifier.GaussianWords`, ``views="majority"``).

The tags (``tags-train.csv``) give the words; ``TAGS.md`` gives the protocol: 38 training
objects, accuracy estimated by cross-validation over objects (the held-out objects are
not available here).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import DatasetError, ParameterError

__all__ = [
    "COLOUR_WORDS",
    "TEMPERATURE_WORDS",
    "WORD_RGB",
    "CoilObject",
    "default_coil_dir",
    "load_tags",
    "segment_features",
    "object_mask",
    "pixel_features",
    "pixel_word_shares",
    "WORD_WINDOWS",
    "image_features",
    "object_features",
    "rgb_to_lab",
    "lab_to_rgb",
    "feature_space",
    "merge_clusters",
    "COIL_FEATURES",
]

COLOUR_WORDS = ("black", "blue", "gray", "green", "red", "white", "yellow")
TEMPERATURE_WORDS = ("cool", "neutral", "warm")
WORD_RGB = {
    "black": (20, 20, 20),
    "gray": (128, 128, 128),
    "white": (245, 245, 245),
    "red": (215, 30, 30),
    "green": (30, 160, 50),
    "blue": (30, 70, 210),
    "yellow": (245, 215, 20),
    "warm": (220, 60, 30),
    "cool": (40, 90, 220),
    "neutral": (235, 235, 235),
}

SEG_DELTA = 12.0
# The segmentation parameters the colour features were tuned and measured with, pinned
# so that later changes of curiosa's default perception config do not move them (only
# those the installed PerceptionConfig knows are passed).
COLOUR_SEGMENTATION = {
    "a": 0.1,
    "b": 0.4,
    "c": 0.8,
    "compare": "region",
    "min_size": 0.0005,
    "merge": 1.0,
    # the grey-axis damping of alpha (issue 4's segmentation change) was not there when
    # these features were measured; with it colour CV is the same (60.0 %, GA seed 0)
    "grey_chroma": 0.0,
}
BG_L = 20.0
BG_CHROMA = 12.0
# The turntable seen through a hole (a handle) does not touch the border; it is darker and
# greyer than any black print of the tagged objects (L* >= 15, measured on views 0°).
HOLE_L = 13.0
HOLE_CHROMA = 6.0
# Lightness normalisation of the "shade" feature space (feature_space).
L_REF = 60.0
L_DARK = 30.0

# Generous CIELAB (D65) windows of the seven colour words for reading what an image shows
# pixel by pixel (pixel_word_shares; the bench's "what the images show of the tags"):
# (L* from, L* to, C*ab from, C*ab to, hue from, hue to) in degrees, the hue range
# wrapping through 0 when "from" > "to". Greys by lightness; the chromatic words by hue
# angle with a low chroma floor, so a dark or dull print still counts.
WORD_WINDOWS: dict[str, tuple[float, float, float, float, float, float]] = {
    "black": (0.0, 30.0, 0.0, 20.0, 0.0, 360.0),
    "gray": (30.0, 70.0, 0.0, 12.0, 0.0, 360.0),
    "white": (70.0, 101.0, 0.0, 15.0, 0.0, 360.0),
    "red": (0.0, 101.0, 20.0, 1e9, 330.0, 45.0),
    "yellow": (0.0, 101.0, 30.0, 1e9, 60.0, 105.0),
    "green": (0.0, 101.0, 10.0, 1e9, 105.0, 200.0),
    "blue": (0.0, 101.0, 10.0, 1e9, 200.0, 320.0),
}

# The two feature sets: "thesis" = CIELAB means of the segments, all views pooled;
# "default" = shading-normalised chromaticity, lightness at half weight (k_L = 2 of
# CIE94 / CIEDE2000: shading moves L* far more than the surface colour does), holes
# dropped, per-view areas kept.
COIL_FEATURES: dict[str, dict] = {
    "thesis": dict(space="lab", holes=False, per_view=False, delta=SEG_DELTA,
                   min_area=0.003, merge=8.0, k_l=1.0),
    "default": dict(space="shade", holes=True, per_view=True, delta=SEG_DELTA,
                    min_area=0.003, merge=8.0, k_l=2.0),
}


def default_coil_dir() -> Path:
    """``$CURIOSA_COIL``, else ``coil100`` in the shared data folder
    (:func:`curiosa.paths.shared_data`)."""
    env = os.environ.get("CURIOSA_COIL")
    if env:
        return Path(env)
    from ..paths import shared_data

    return shared_data("coil100")


def rgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB (0..255, any shape (..., 3)) to CIELAB (D65)."""
    from skimage.color import rgb2lab

    a = np.asarray(rgb, dtype=float) / 255.0
    shp = a.shape
    return rgb2lab(a.reshape(-1, 1, 3)).reshape(shp)


def lab_to_rgb(lab: np.ndarray) -> np.ndarray:
    """CIELAB to sRGB uint8 (clipped)."""
    from skimage.color import lab2rgb

    a = np.asarray(lab, dtype=float)
    shp = a.shape
    out = lab2rgb(a.reshape(-1, 1, 3)).reshape(shp)
    return np.clip(np.round(out * 255), 0, 255).astype(np.uint8)


@dataclass
class CoilObject:
    """One tagged COIL-100 object."""

    number: int
    colours: tuple[str, ...]
    temperature: tuple[str, ...]

    def words(self, task: str = "colour") -> tuple[str, ...]:
        return self.colours if task == "colour" else self.temperature


def load_tags(coil_dir: str | Path | None = None) -> list[CoilObject]:
    """The 38 training objects of ``tags-train.csv``."""
    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    f = d / "tags-train.csv"
    if not f.is_file():
        raise DatasetError(f"no tags-train.csv in {d} (COIL-100 colour tags)")
    out = []
    with f.open(newline="") as fh:
        for row in csv.DictReader(fh):
            out.append(
                CoilObject(
                    int(row["object"]),
                    tuple(sorted(row["colours"].split())),
                    tuple(sorted(row["temperature"].split())),
                )
            )
    if not out:
        raise DatasetError(f"{f} lists no object")
    return out


def segment_features(
    image: np.ndarray,
    labels: np.ndarray,
    *,
    bg_l: float = BG_L,
    bg_chroma: float = BG_CHROMA,
    holes: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """CIELAB mean and pixel count of each object segment (background rule applied).

    Returns
    -------
    lab : (n, 3) float, area : (n,) float
    """
    lab, cnt, keep = _segment_stats(image, labels, bg_l, bg_chroma, holes)
    return lab[keep], cnt[keep]


def _segment_stats(
    image: np.ndarray, labels: np.ndarray, bg_l: float, bg_chroma: float, holes: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CIELAB mean, pixel count and "part of the object" flag of every label."""
    img = np.asarray(image)
    lab_ids = labels.ravel()
    n = int(lab_ids.max()) + 1
    cnt = np.bincount(lab_ids, minlength=n).astype(float)
    rgb = np.stack(
        [np.bincount(lab_ids, img[..., c].ravel().astype(float), n) for c in range(3)], axis=1
    ) / np.maximum(cnt, 1)[:, None]
    lab = rgb_to_lab(rgb)
    border = np.zeros(n, dtype=bool)
    border[np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))] = True
    chroma = np.hypot(lab[:, 1], lab[:, 2])
    bg = border & (lab[:, 0] < bg_l) & (chroma < bg_chroma)
    if holes:
        bg |= (lab[:, 0] < HOLE_L) & (chroma < HOLE_CHROMA)
    return lab, cnt, ~bg & (cnt > 0)


def _segment_colours(image: np.ndarray, delta: float) -> np.ndarray:
    """curiosa's segmentation with the parameters the colour features were measured with."""
    from dataclasses import fields

    from .. import segment
    from ..config import PerceptionConfig

    known = {f.name for f in fields(PerceptionConfig)}
    params = {k: v for k, v in COLOUR_SEGMENTATION.items() if k in known}
    return segment(image, delta=delta, **params)


def object_mask(image: np.ndarray, *, delta: float = SEG_DELTA, holes: bool = True) -> np.ndarray:
    """(H, W) bool: the pixels of a COIL view that belong to the object, by the
    background rule of the colour features (the turntable, and with ``holes`` the
    turntable seen through a handle, are not part of it)."""
    labels = _segment_colours(image, delta)
    _, _, keep = _segment_stats(image, labels, BG_L, BG_CHROMA, holes)
    return keep[labels]


def pixel_word_shares(
    image: np.ndarray, words: Sequence[str] = COLOUR_WORDS, mask: np.ndarray | None = None
) -> dict[str, float]:
    """Share of the object's pixels whose own CIELAB colour lies in each word's
    :data:`WORD_WINDOWS` (no segmentation, no learning: what the image shows).

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB
    mask : (H, W) bool, optional
        The object's pixels (default :func:`object_mask`).

    Returns
    -------
    {word: share in [0, 1]}; the windows may overlap (a dark, dull green is black and
    green) and need not cover every colour.
    """
    from .._validate import as_rgb_image

    img = as_rgb_image(image)
    m = object_mask(img) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != img.shape[:2]:
        raise ParameterError(f"mask of shape {m.shape} for an image of {img.shape[:2]}")
    if not m.any():
        return dict.fromkeys(words, 0.0)
    lab = rgb_to_lab(img[m].astype(float))
    L = lab[:, 0]
    c = np.hypot(lab[:, 1], lab[:, 2])
    h = np.degrees(np.arctan2(lab[:, 2], lab[:, 1])) % 360.0
    out = {}
    for w in words:
        if w not in WORD_WINDOWS:
            raise ParameterError(f"no colour window for the word {w!r}: "
                                 f"{sorted(WORD_WINDOWS)}")
        l_lo, l_hi, c_lo, c_hi, h_lo, h_hi = WORD_WINDOWS[w]
        hue = (h >= h_lo) & (h < h_hi) if h_lo <= h_hi else (h >= h_lo) | (h < h_hi)
        sel = (L >= l_lo) & (L < l_hi) & (c >= c_lo) & (c < c_hi) & hue
        out[w] = float(sel.mean())
    return out


def feature_space(lab: np.ndarray, space: str = "lab", k_l: float = 1.0) -> np.ndarray:
    """CIELAB colours (..., 3) in the feature space the colour words are learned in.

    ``"lab"``: CIELAB itself (thesis). ``"shade"``: L* with a* and b* divided by the
    lightness, ``a' = a* x (L_REF + 16) / (max(L*, L_DARK) + 16)``: a shading factor s
    multiplies X, Y, Z, hence both L* + 16 and a*, b* by s^(1/3) (the cube root of
    CIELAB), so a'/b' stay put when a surface turns away from the lamp and only L*
    moves; the shaded side of a yellow duck keeps the chromaticity of its lit side
    instead of drifting towards "black". L_REF = 60 leaves mid-tones unchanged;
    below L_DARK = 30 the ratio is frozen, because the chromaticity of near-black
    pixels is noise.

    ``k_l`` divides the lightness axis (the parametric factor k_L of CIE94 / CIEDE2000,
    2 for textiles): distances then weigh a lightness difference less than a
    chromaticity difference.
    """
    lab = np.asarray(lab, dtype=float)
    if space == "lab":
        out = lab.copy()
        out[..., 0] /= k_l
        return out
    if space != "shade":
        raise ValueError(f"unknown colour feature space {space!r}: 'lab' or 'shade'")
    L = lab[..., 0]
    f = (L_REF + 16.0) / (np.maximum(L, L_DARK) + 16.0)
    return np.stack([L / k_l, lab[..., 1] * f, lab[..., 2] * f], axis=-1)


def merge_clusters(
    lab: np.ndarray, area: np.ndarray, merge: float = 8.0
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy area-weighted merge of colours closer than ``merge`` ΔE (largest first).

    ``area`` is ``(n,)`` or per view ``(n, g)``: the per-view areas of merged colours add
    up, so a cluster remembers how much of each view it covers."""
    area = np.asarray(area, dtype=float)
    tot = area.sum(axis=1) if area.ndim == 2 else area
    order = np.argsort(-tot, kind="stable")
    cents: list[np.ndarray] = []
    ws: list[float] = []
    members: list[list[int]] = []
    for i in order:
        x, a = lab[i], tot[i]
        if cents:
            c = np.array(cents)
            d = np.linalg.norm(c - x, axis=1)
            j = int(np.argmin(d))
            if d[j] < merge:
                t = ws[j] + a
                cents[j] = (cents[j] * ws[j] + x * a) / t if t > 0 else cents[j]
                ws[j] = t
                members[j].append(int(i))
                continue
        cents.append(x.astype(float))
        ws.append(float(a))
        members.append([int(i)])
    c = np.array(cents).reshape(-1, lab.shape[1] if lab.ndim == 2 else 3)
    if area.ndim == 1:
        return c, np.array(ws)
    return c, np.array([area[m].sum(axis=0) for m in members]).reshape(-1, area.shape[1])


def image_features(
    image: np.ndarray, *, features: str = "default", **overrides
) -> tuple[np.ndarray, np.ndarray]:
    """Segments of one image of an object: colours in the feature space of the feature
    set ``features`` (:data:`COIL_FEATURES`, :func:`feature_space`) and area shares
    (sum 1). ``overrides`` replace single parameters (``space``, ``k_l``, ``holes``,
    ``delta``, ``min_area``; the others concern several views and are ignored).

    ``holes``: also drop segments of the turntable's colour that do not touch the border
    (``L* < HOLE_L``, ``C*ab < HOLE_CHROMA``): the background seen through a mug's handle."""
    p = _feature_params(features, overrides)
    lab, share = _lab_segments(image, float(p["delta"]), float(p["min_area"]), bool(p["holes"]))
    return feature_space(lab, p["space"], p["k_l"]), share


def _feature_params(features: str, overrides: dict) -> dict:
    if features not in COIL_FEATURES:
        raise ValueError(f"unknown COIL feature set {features!r}: {sorted(COIL_FEATURES)}")
    p = {**COIL_FEATURES[features], **overrides}
    unknown = set(p) - set(COIL_FEATURES["default"])
    if unknown:
        raise TypeError(f"unknown feature parameter(s) {sorted(unknown)}")
    return p


def _lab_segments(
    image: np.ndarray, delta: float, min_area: float, holes: bool
) -> tuple[np.ndarray, np.ndarray]:
    labels = _segment_colours(image, delta)
    lab, area = segment_features(image, labels, holes=holes)
    if area.size == 0 or area.sum() <= 0:
        return np.zeros((0, 3)), np.zeros(0)
    share = area / area.sum()
    keep = share >= min_area
    return lab[keep], share[keep] / share[keep].sum()


@lru_cache(maxsize=8192)
def _view_segments(
    path: str, delta: float, min_area: float, holes: bool
) -> tuple[np.ndarray, np.ndarray]:
    from .. import load_image

    return _lab_segments(load_image(path), delta, min_area, holes)


def pixel_features(
    number: int,
    views: Sequence[int] = tuple(range(0, 360, 30)),
    *,
    coil_dir: str | Path | None = None,
    step: float = 4.0,
    merge: float = 8.0,
    min_area: float = 0.003,
) -> tuple[np.ndarray, np.ndarray]:
    """Features of a COIL object from its pixels instead of its segments' means: the
    object's pixels (:func:`object_mask`) in the default feature space, binned on a grid
    of ``step`` units, the bins merged into clusters no wider than ``merge``
    (:func:`merge_clusters`), clusters under ``min_area`` of a view dropped, then all
    views pooled as :func:`object_features` pools them. A check on the segmentation: a
    thin print that no segment mean shows keeps its own pixels here.

    Returns
    -------
    x : (n, 3) cluster colours; weights : (n,) area shares summing to 1.
    """
    from .. import load_image

    p = COIL_FEATURES["default"]
    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    xs, ws = [], []
    for g, v in enumerate(views):
        path = d / f"obj{number}__{v}.png"
        if not path.is_file():
            raise DatasetError(f"missing COIL image {path}")
        img = load_image(path)
        m = object_mask(img)
        if not m.any():
            continue
        x = feature_space(rgb_to_lab(img[m].astype(float)), p["space"], p["k_l"])
        _, inv, cnt = np.unique(np.round(x / step).astype(int), axis=0, return_inverse=True,
                                return_counts=True)
        inv = inv.ravel()
        mean = np.stack([np.bincount(inv, x[:, c]) for c in range(3)], axis=1) / cnt[:, None]
        c, cw = merge_clusters(mean, cnt / cnt.sum(), merge)
        keep = cw >= min_area
        wv = np.zeros((int(keep.sum()), len(views)))
        wv[:, g] = cw[keep] / cw[keep].sum() / len(views)
        xs.append(c[keep])
        ws.append(wv)
    if not xs:
        raise DatasetError(f"object {number}: no object pixel in the views {list(views)}")
    c, cw = merge_clusters(np.concatenate(xs), np.concatenate(ws), merge)
    w = cw.sum(axis=1)
    return c, w / w.sum()  # a view without object pixels takes no share


def object_features(
    number: int,
    views: Sequence[int] = tuple(range(0, 360, 30)),
    *,
    coil_dir: str | Path | None = None,
    features: str = "default",
    **overrides,
) -> tuple[np.ndarray, np.ndarray]:
    """Features of a COIL object: colour clusters over ``views`` (angles in degrees).

    Parameters
    ----------
    features : {"default", "thesis"}
        Base parameter set (:data:`COIL_FEATURES`); ``overrides`` (``space``, ``holes``,
        ``per_view``, ``delta``, ``min_area``, ``merge``) replace single parameters.

    Returns
    -------
    x : (n, 3) cluster colours in the feature space;
    weights : (n,) area shares summing to 1, or with ``per_view`` (n, len(views)): the
        share of each view each cluster covers (each view's column sums to 1/len(views)).
    """
    p = _feature_params(features, overrides)
    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    labs, ws = [], []
    g_n = len(views)
    for g, v in enumerate(views):
        path = d / f"obj{number}__{v}.png"
        if not path.is_file():
            raise DatasetError(f"missing COIL image {path}")
        lab, w = _view_segments(str(path), float(p["delta"]), float(p["min_area"]),
                                bool(p["holes"]))
        wv = np.zeros((len(w), g_n))
        wv[:, g] = w / g_n
        labs.append(lab)
        ws.append(wv)
    lab = np.concatenate(labs)
    w = np.concatenate(ws)
    if lab.size == 0:
        raise DatasetError(f"object {number}: no object segment in the views {list(views)}")
    x = feature_space(lab, p["space"], p["k_l"])
    c, cw = merge_clusters(x, w, p["merge"])
    return (c, cw) if p["per_view"] else (c, cw.sum(axis=1))
