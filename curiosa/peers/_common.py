"""Input checks and small helpers shared by the peer methods."""

from __future__ import annotations

import cv2
import numpy as np

from .._validate import as_rgb_image
from ..errors import ImageError

__all__ = ["as_rgb_image", "as_map", "as_labels", "normalize", "rgb_to_lab"]


def as_map(sal: object, shape: tuple[int, int] | None = None, name: str = "sal") -> np.ndarray:
    """Return a saliency map as a C-contiguous (H, W) float32 array or raise ImageError.

    Parameters
    ----------
    sal : (H, W) array_like of real numbers
        Saliency map, usually in [0, 1] (any finite range is accepted: thresholds are
        relative to the map's own mean).
    shape : tuple of int, optional
        Required ``(H, W)``, e.g. the image's.
    name : str
        Name used in error messages.
    """
    if not isinstance(sal, np.ndarray):
        raise ImageError(f"{name} must be a numpy array of shape (H, W), got {type(sal).__name__}")
    if sal.ndim == 3 and sal.shape[2] == 1:
        sal = sal[:, :, 0]
    if sal.ndim != 2:
        raise ImageError(f"{name} must be a 2-D saliency map (H, W), got shape {sal.shape}")
    if sal.size == 0:
        raise ImageError(f"{name} is empty (shape {sal.shape})")
    if not (np.issubdtype(sal.dtype, np.number) or sal.dtype == np.bool_):
        raise ImageError(f"{name} has unsupported dtype {sal.dtype}; expected float")
    out = np.ascontiguousarray(sal, dtype=np.float32)
    if not np.all(np.isfinite(out)):
        raise ImageError(f"{name} contains NaN or infinite values")
    if shape is not None and out.shape != tuple(shape):
        raise ImageError(f"{name} has shape {out.shape} but the image is {tuple(shape)}")
    return out


def as_labels(labels: object, shape: tuple[int, int], name: str = "labels") -> np.ndarray:
    """Return a label image as (H, W) int32 with labels 0 .. n-1 (relabelled densely)."""
    if not isinstance(labels, np.ndarray) or labels.ndim != 2:
        raise ImageError(f"{name} must be an (H, W) integer array")
    if not np.issubdtype(labels.dtype, np.integer):
        raise ImageError(f"{name} must hold integers, got dtype {labels.dtype}")
    if labels.shape != tuple(shape):
        raise ImageError(f"{name} has shape {labels.shape} but the image is {tuple(shape)}")
    _, dense = np.unique(labels, return_inverse=True)
    return dense.reshape(labels.shape).astype(np.int32)


def normalize(sal: np.ndarray) -> np.ndarray:
    """Min–max scale a map to [0, 1] as float32 (a constant map becomes all zeros)."""
    sal = np.asarray(sal, dtype=np.float32)
    lo = float(sal.min())
    hi = float(sal.max())
    if not np.isfinite(hi - lo) or hi - lo <= 1e-12:
        return np.zeros(sal.shape, np.float32)
    out = sal - np.float32(lo)
    out *= np.float32(1.0 / (hi - lo))
    np.clip(out, 0.0, 1.0, out=out)
    return out


def rgb_to_lab(image: np.ndarray) -> np.ndarray:
    """CIE L*a*b* of an (H, W, 3) uint8 RGB image (D65, sRGB gamma), float32.

    L in [0, 100], a and b roughly in [-128, 127] (OpenCV's float conversion).
    """
    return cv2.cvtColor(image.astype(np.float32) * np.float32(1.0 / 255.0), cv2.COLOR_RGB2Lab)
