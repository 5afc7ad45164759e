"""Pictures of what the pipeline saw: saliency maps, false-colour segmentations and
fragment overlays, as uint8 RGB arrays ready to save."""

from __future__ import annotations

import os

import cv2
import numpy as np

from .extraction import Fragment

_OUTLINE = (255, 230, 0)


def saliency_to_rgb(sal: np.ndarray) -> np.ndarray:
    """(H, W) float in [0, 1] -> (H, W, 3) uint8 with the 'inferno' colour map."""
    grey = np.clip(sal * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(grey, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)


def labels_to_rgb(labels: np.ndarray, seed: int = 7) -> np.ndarray:
    """(H, W) int labels -> (H, W, 3) uint8, a random but fixed colour per label."""
    rng = np.random.default_rng(seed)
    palette = rng.integers(40, 256, size=(int(labels.max()) + 1, 3), dtype=np.uint8)
    return palette[labels]


def overlay_fragments(image: np.ndarray, fragments: list[Fragment]) -> np.ndarray:
    """The image, dimmed outside the fragments, each fragment outlined and numbered 1..n."""
    out = (image.astype(np.float32) * 0.45).astype(np.uint8)
    scale = max(image.shape[:2]) / 320.0
    thick = max(1, int(round(1.5 * scale)))
    for f in fragments:
        out[f.mask] = image[f.mask]
    for i, f in enumerate(fragments, start=1):
        contours, _ = cv2.findContours(
            f.mask.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        cv2.drawContours(out, contours, -1, _OUTLINE, thick)
        x, y, w, h = f.bbox
        org = (x + 2, y + int(14 * scale))
        cv2.putText(
            out,
            str(i),
            org,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5 * scale,
            (0, 0, 0),
            thick + 2,
            cv2.LINE_AA,
        )
        cv2.putText(
            out, str(i), org, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, _OUTLINE, thick, cv2.LINE_AA
        )
    return out


def save_png(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 RGB or (H, W) array as PNG."""
    arr = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), arr):
        raise OSError(f"could not write {path}")
