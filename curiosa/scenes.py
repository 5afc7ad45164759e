"""Synthetic multi-view object scenes with clutter, for tests and the ``bench objects``.

COIL-100 views (objects on a turntable, one view every 10°, black background) are cut out
(the mask is the non-black part) and pasted onto cluttered photographs (SOD / ECSSD) away
from the photograph's own salient object (its ground-truth mask), with other COIL objects
as distractors. Everything is drawn from a ``numpy.random.Generator``, so a seed fixes
the scenes.

Cut-out of a COIL view: pixels whose largest channel exceeds ``threshold`` (40; the
background is ~25 with sensor noise up to ~50 in places), closed with a 5 x 5 square, holes
filled, the largest connected component kept.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from .errors import DatasetError
from .io import load_image

__all__ = [
    "Placed",
    "Scene",
    "coil_path",
    "coil_view",
    "compose",
    "list_backgrounds",
    "load_background",
    "mask_iou",
    "parse_coil_name",
]

_COIL_RE = re.compile(r"obj(\d+)__(\d+)\.png$")


def coil_path(root: str | os.PathLike, obj: int, angle: int) -> Path:
    """Path of COIL-100 object ``obj`` (1..100) at turntable ``angle`` (degrees)."""
    p = Path(root) / f"obj{obj}__{angle}.png"
    if not p.exists():
        raise DatasetError(f"{p}: no such COIL-100 view")
    return p


def coil_view(path: str | os.PathLike, threshold: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """A COIL view cut out of its black background.

    Returns
    -------
    crop : (h, w, 3) uint8
        The object's bounding box.
    mask : (h, w) bool
        The object's pixels.
    """
    img = load_image(path)
    m = img.max(axis=2) > threshold
    m = cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
    m = ndimage.binary_fill_holes(m)
    lab, n = ndimage.label(m)
    if n == 0:
        raise DatasetError(f"{path}: no object found on the black background")
    if n > 1:
        sizes = ndimage.sum(m, lab, index=np.arange(1, n + 1))
        m = lab == (int(np.argmax(sizes)) + 1)
    ys, xs = np.nonzero(m)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    return img[y0:y1, x0:x1].copy(), m[y0:y1, x0:x1].copy()


def load_background(image_path: str | os.PathLike, mask_path: str | os.PathLike | None,
                    size: tuple[int, int] = (320, 240)) -> tuple[np.ndarray, np.ndarray]:
    """A photograph resized and centre-cropped to ``size`` (w, h), with its GT mask
    (all False when ``mask_path`` is None)."""
    img = load_image(image_path)
    w, h = size
    ih, iw = img.shape[:2]
    s = max(w / iw, h / ih)
    nw, nh = max(w, round(iw * s)), max(h, round(ih * s))
    img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
    x0, y0 = (nw - w) // 2, (nh - h) // 2
    img = img[y0 : y0 + h, x0 : x0 + w].copy()
    if mask_path is None:
        return img, np.zeros((h, w), bool)
    m = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise DatasetError(f"{mask_path}: cannot read mask")
    m = cv2.resize(m, (nw, nh), interpolation=cv2.INTER_NEAREST)[y0 : y0 + h, x0 : x0 + w]
    return img, m >= 128


@dataclass
class Placed:
    """One object pasted into a scene."""

    label: int
    mask: np.ndarray = field(repr=False)
    bbox: tuple[int, int, int, int]

    @property
    def area(self) -> int:
        return int(self.mask.sum())


@dataclass
class Scene:
    """A composited image and what was pasted where (first object = the target)."""

    image: np.ndarray = field(repr=False)
    objects: list[Placed]
    background: str = ""


def _resize_object(crop, mask, long_side):
    h, w = mask.shape
    s = long_side / max(h, w)
    nw, nh = max(4, round(w * s)), max(4, round(h * s))
    c = cv2.resize(crop, (nw, nh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    m = cv2.resize(mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST) > 0
    return c, m


def _place(occupied: np.ndarray, w: int, h: int, rng: np.random.Generator,
           tries: int = 60) -> tuple[int, int]:
    H, W = occupied.shape
    ii = cv2.integral(occupied.astype(np.uint8))
    best, best_cost = (0, 0), None
    for _ in range(tries):
        x = int(rng.integers(0, max(1, W - w + 1)))
        y = int(rng.integers(0, max(1, H - h + 1)))
        cost = ii[y + h, x + w] - ii[y, x + w] - ii[y + h, x] + ii[y, x]
        if best_cost is None or cost < best_cost:
            best, best_cost = (x, y), cost
            if cost == 0:
                break
    return best


def compose(background: np.ndarray, avoid: np.ndarray, objects, rng: np.random.Generator,
            sizes) -> Scene:
    """Paste objects onto a background, each where it overlaps least with ``avoid`` (the
    photograph's salient region) and the objects already pasted.

    Parameters
    ----------
    background : (H, W, 3) uint8
    avoid : (H, W) bool
    objects : list of (label, crop, mask)
        Pasted in order; the first is the scene's target.
    rng : numpy Generator
    sizes : list of int
        Long side in pixels of each object after resizing.

    Returns
    -------
    Scene
    """
    img = background.copy()
    occupied = avoid.copy()
    placed: list[Placed] = []
    full_masks = []
    for (label, crop, mask), side in zip(objects, sizes, strict=True):
        c, m = _resize_object(crop, mask, side)
        h, w = m.shape
        x, y = _place(occupied, w, h, rng)
        region = img[y : y + h, x : x + w]
        region[m] = c[m]
        fm = np.zeros(avoid.shape, bool)
        fm[y : y + h, x : x + w] = m
        # a pasted object hides what it covers of the earlier ones
        for p in placed:
            p.mask &= ~fm
        full_masks.append(fm)
        occupied[y : y + h, x : x + w] |= m
        placed.append(Placed(int(label), fm, (x, y, w, h)))
    for p in placed:
        ys, xs = np.nonzero(p.mask)
        if len(xs):
            p.bbox = (int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1),
                      int(ys.max() - ys.min() + 1))
    return Scene(img, placed)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks (0 when both are empty)."""
    u = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / u) if u else 0.0


def list_backgrounds(root: str | os.PathLike) -> list[tuple[Path, Path | None]]:
    """(image, mask) pairs of a saliency dataset folder (``images/`` + ``masks/``)."""
    root = Path(root)
    imgs = sorted((root / "images").glob("*"))
    if not imgs:
        raise DatasetError(f"{root}: no images/ folder with images")
    out = []
    for p in imgs:
        m = root / "masks" / (p.stem + ".png")
        out.append((p, m if m.exists() else None))
    return out


def parse_coil_name(name: str) -> tuple[int, int] | None:
    """(object, angle) of a COIL-100 file name, None if it is not one."""
    m = _COIL_RE.search(name)
    return (int(m.group(1)), int(m.group(2))) if m else None
