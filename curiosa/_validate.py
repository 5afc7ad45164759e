"""Checks shared by the public functions, so bad arrays fail early with a clear message."""

from __future__ import annotations

import numpy as np

from .errors import ImageError, ParameterError

MIN_SIDE = 8


def as_rgb_image(image: object, name: str = "image") -> np.ndarray:
    """Return ``image`` as a C-contiguous (H, W, 3) uint8 array or raise ImageError.

    Accepts uint8 RGB as is; float images in [0, 1] are scaled to uint8; greyscale (H, W)
    arrays are expanded to three channels; a fourth (alpha) channel is dropped.
    """
    if not isinstance(image, np.ndarray):
        raise ImageError(
            f"{name} must be a numpy array of shape (H, W, 3), got {type(image).__name__}"
        )
    arr = image
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ImageError(f"{name} must have shape (H, W, 3) (RGB), got shape {image.shape}")
    if arr.shape[2] == 4:
        arr = arr[:, :, :3]
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ImageError(f"{name} is empty (shape {image.shape})")
    if arr.dtype == np.uint8:
        pass
    elif arr.dtype == np.bool_:
        arr = arr.astype(np.uint8) * 255
    elif np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise ImageError(f"{name} contains NaN or infinite values")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0.0 or hi > 1.0:
            raise ImageError(
                f"{name} is a float image with values in [{lo:.3g}, {hi:.3g}]; "
                "float images must lie in [0, 1] (or pass uint8 in [0, 255])"
            )
        arr = np.round(arr * 255.0).astype(np.uint8)
    elif arr.dtype == np.uint16:
        arr = (arr >> 8).astype(np.uint8)
    elif np.issubdtype(arr.dtype, np.integer):
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > 255:
            raise ImageError(
                f"{name} has integer values in [{lo}, {hi}]; expected uint8 in [0, 255]"
            )
        arr = arr.astype(np.uint8)
    else:
        raise ImageError(f"{name} has unsupported dtype {image.dtype}; expected uint8 RGB")
    return np.ascontiguousarray(arr)


def check_p(p: float) -> float:
    """Validate the visual attention scale p (fraction of the image's long side)."""
    try:
        pf = float(p)
    except (TypeError, ValueError):
        raise ParameterError(f"p must be a number in (0, 1], got {p!r}") from None
    if not (0.0 < pf <= 1.0):
        raise ParameterError(f"p must be in (0, 1] (fraction of the long side), got {pf}")
    return pf


def check_int(value: object, name: str, minimum: int, optional: bool = False) -> int | None:
    """``value`` as an int of at least ``minimum`` (None allowed when ``optional``);
    a bool, a float or a smaller number is a :class:`ParameterError` naming ``name``."""
    if optional and value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}"
                             f"{' or None' if optional else ''}, got {value!r}")
    return int(value)


def parse_size(text: str, what: str = "size") -> tuple[int, int]:
    """``"640x480"`` as ``(640, 480)``, or a ParameterError naming ``what``."""
    try:
        w, h = (int(v) for v in str(text).lower().strip().split("x"))
    except ValueError:
        raise ParameterError(f"{what} must look like 640x480, got {text!r}") from None
    return w, h
