"""Reading images from disk into the array layout every curiosa function takes."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from ._validate import MIN_SIDE
from .errors import ImageError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".pnm", ".tif", ".tiff")


def load_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as an (H, W, 3) uint8 RGB array.

    PNG, JPEG, BMP, PPM/PGM and TIFF are read. Greyscale is expanded to three channels,
    an alpha channel is dropped, 16-bit images are scaled to 8 bits.

    Parameters
    ----------
    path : str or path-like
        The image file.

    Returns
    -------
    (H, W, 3) uint8 ndarray
        RGB pixels, C-contiguous.

    Raises
    ------
    curiosa.ImageError
        The file is missing, is a folder, is empty, is not an image, is truncated or
        corrupt, or is smaller than 8 x 8 pixels. The message names the file.
    """
    p = Path(path)
    if not p.exists():
        raise ImageError(f"{p}: no such file")
    if p.is_dir():
        raise ImageError(f"{p}: is a folder, not an image file")
    data = p.read_bytes()
    if not data:
        raise ImageError(f"{p}: the file is empty (0 bytes)")
    _check_decodes_whole(p)
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        arr = _decode_with_pillow(p)
    else:
        arr = _to_rgb8(arr, p)
    if arr.shape[0] < MIN_SIDE or arr.shape[1] < MIN_SIDE:
        raise ImageError(
            f"{p}: image is {arr.shape[1]}x{arr.shape[0]} pixels; "
            f"at least {MIN_SIDE}x{MIN_SIDE} is needed"
        )
    return np.ascontiguousarray(arr)


def _check_decodes_whole(p: Path) -> None:
    # Pillow notices truncated and corrupt streams that OpenCV decodes silently
    # (a cut JPEG comes back grey at the bottom from cv2.imdecode).
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(p) as im:
                im.load()
    except UnidentifiedImageError:
        raise ImageError(f"{p}: not an image file (unrecognised format)") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise ImageError(f"{p}: corrupt or truncated image ({exc})") from None
    except Image.DecompressionBombWarning as exc:
        raise ImageError(f"{p}: image is too large to load safely ({exc})") from None


def _decode_with_pillow(p: Path) -> np.ndarray:
    with Image.open(p) as im:
        if im.mode in ("I;16", "I;16B", "I;16L", "I"):
            a = np.asarray(im).astype(np.float64)
            a = np.clip(a / 257.0 if a.max() > 255 else a, 0, 255).astype(np.uint8)
            return np.repeat(a[:, :, None], 3, axis=2)
        return np.asarray(im.convert("RGB"))


def _to_rgb8(arr: np.ndarray, p: Path) -> np.ndarray:
    if arr.dtype == np.uint16:
        arr = (arr.astype(np.uint32) * 255 + 32767) // 65535
        arr = arr.astype(np.uint8)
    elif arr.dtype in (np.float32, np.float64):
        arr = np.clip(np.nan_to_num(arr) * 255.0, 0, 255).astype(np.uint8)
    elif arr.dtype != np.uint8:
        raise ImageError(f"{p}: unsupported pixel type {arr.dtype}")
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2)
    if arr.shape[2] == 1:
        return np.repeat(arr, 3, axis=2)
    if arr.shape[2] == 2:  # grey + alpha
        return np.repeat(arr[:, :, :1], 3, axis=2)
    if arr.shape[2] == 4:
        return cv2.cvtColor(arr, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)


def list_images(paths: list[str | os.PathLike]) -> list[Path]:
    """Expand files and folders into a sorted list of image files.

    Raises ImageError naming any path that does not exist or a folder holding no image.
    """
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise ImageError(f"{p}: folder holds no image ({', '.join(IMAGE_SUFFIXES)})")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise ImageError(f"{p}: no such file or folder")
    return out
