"""Helpers for the object-learning tests: COIL fixture views, fragments, scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from curiosa.extraction import Fragment
from curiosa.scenes import coil_view, compose, load_background

OBJECTS = Path(__file__).parent / "fixtures" / "objects"
OBJ_IDS = (1, 16, 19)  # yellow box, flowered mug, red toy truck
LEARN = (0, 20, 40)
STREAM = (0, 10, 20, 30, 40)  # consecutive turntable views
HELD_OUT = (10, 30)
BACKGROUNDS = ("bg_sod_100075", "bg_ecssd_0002")


def view(obj: int, angle: int) -> tuple[np.ndarray, np.ndarray]:
    return coil_view(OBJECTS / f"obj{obj}__{angle}.png")


def fragment(obj: int, angle: int, size=(200, 200), at=(20, 10)) -> Fragment:
    """A Fragment holding a COIL view pasted on a black canvas (as if extracted)."""
    crop, mask = view(obj, angle)
    img = np.zeros((*size, 3), np.uint8)
    full = np.zeros(size, bool)
    h, w = mask.shape
    x, y = at
    img[y : y + h, x : x + w] = crop
    full[y : y + h, x : x + w] = mask
    return Fragment(full, (x, y, w, h), int(mask.sum()), 0.5, image=img)


def background(k: int) -> tuple[np.ndarray, np.ndarray]:
    stem = BACKGROUNDS[k]
    return load_background(OBJECTS / f"{stem}.jpg", OBJECTS / f"{stem}_mask.png")


def scene(target: int | None, angle: int, distractor: int | None, bg: int, seed: int,
          side: int = 110):
    rng = np.random.default_rng(seed)
    img, avoid = background(bg)
    items, sizes = [], []
    if target is not None:
        items.append((target, *view(target, angle)))
        sizes.append(side)
    if distractor is not None:
        items.append((distractor, *view(distractor, 0)))
        sizes.append(80)
    return compose(img, avoid, items, rng, sizes)
