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
largest first, into colour clusters no wider than ``merge`` ΔE (area-weighted means):
these clusters are the observation's features, their area shares its weights.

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

from ..errors import DatasetError

__all__ = [
    "COLOUR_WORDS",
    "TEMPERATURE_WORDS",
    "WORD_RGB",
    "CoilObject",
    "default_coil_dir",
    "load_tags",
    "segment_features",
    "image_features",
    "object_features",
    "rgb_to_lab",
    "lab_to_rgb",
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
}
BG_L = 20.0
BG_CHROMA = 12.0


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
    image: np.ndarray, labels: np.ndarray, *, bg_l: float = BG_L, bg_chroma: float = BG_CHROMA
) -> tuple[np.ndarray, np.ndarray]:
    """CIELAB mean and pixel count of each object segment (background rule applied).

    Returns
    -------
    lab : (n, 3) float, area : (n,) float
    """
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
    keep = ~bg & (cnt > 0)
    return lab[keep], cnt[keep]


def merge_clusters(
    lab: np.ndarray, area: np.ndarray, merge: float = 8.0
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy area-weighted merge of colours closer than ``merge`` ΔE (largest first)."""
    order = np.argsort(-area, kind="stable")
    cents: list[np.ndarray] = []
    ws: list[float] = []
    for i in order:
        x, a = lab[i], area[i]
        if cents:
            c = np.array(cents)
            d = np.linalg.norm(c - x, axis=1)
            j = int(np.argmin(d))
            if d[j] < merge:
                tot = ws[j] + a
                cents[j] = (cents[j] * ws[j] + x * a) / tot
                ws[j] = tot
                continue
        cents.append(x.astype(float))
        ws.append(float(a))
    return np.array(cents).reshape(-1, 3), np.array(ws)


def image_features(
    image: np.ndarray, *, delta: float = SEG_DELTA, min_area: float = 0.003
) -> tuple[np.ndarray, np.ndarray]:
    """Segments of one image of an object: CIELAB means and area shares (sum 1)."""
    from dataclasses import fields

    from .. import segment
    from ..config import PerceptionConfig

    known = {f.name for f in fields(PerceptionConfig)}
    params = {k: v for k, v in COLOUR_SEGMENTATION.items() if k in known}
    labels = segment(image, delta=delta, **params)
    lab, area = segment_features(image, labels)
    if area.size == 0 or area.sum() <= 0:
        return np.zeros((0, 3)), np.zeros(0)
    share = area / area.sum()
    keep = share >= min_area
    return lab[keep], share[keep] / share[keep].sum()


@lru_cache(maxsize=4096)
def _view_features(path: str, delta: float, min_area: float) -> tuple[np.ndarray, np.ndarray]:
    from .. import load_image

    return image_features(load_image(path), delta=delta, min_area=min_area)


def object_features(
    number: int,
    views: Sequence[int] = tuple(range(0, 360, 30)),
    *,
    coil_dir: str | Path | None = None,
    delta: float = SEG_DELTA,
    min_area: float = 0.003,
    merge: float = 8.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Features of a COIL object: colour clusters over ``views`` (angles in degrees).

    Returns
    -------
    lab : (n, 3) CIELAB cluster means; weights : (n,) area shares summing to 1.
    """
    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    labs, ws = [], []
    for v in views:
        p = d / f"obj{number}__{v}.png"
        if not p.is_file():
            raise DatasetError(f"missing COIL image {p}")
        lab, w = _view_features(str(p), float(delta), float(min_area))
        labs.append(lab)
        ws.append(w / len(views))
    lab = np.concatenate(labs)
    w = np.concatenate(ws)
    if lab.size == 0:
        raise DatasetError(f"object {number}: no object segment in the views {list(views)}")
    return merge_clusters(lab, w, merge)
