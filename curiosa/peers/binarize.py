"""Turning a saliency map into objects the way the field (and the thesis) does it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ._common import as_labels, as_map, as_rgb_image

__all__ = ["adaptive_level", "adaptive_threshold", "segment_threshold"]


def adaptive_level(sal: np.ndarray, factor: float = 2.0) -> float:
    """The field's adaptive threshold of a map: ``min(factor * mean(sal), max(sal))``.

    Capping at the map's maximum (1.0 for a map scaled to [0, 1], as in pysodmetrics'
    ``min(2 * mean, 1)``) keeps at least the most salient pixels when the map is bright
    overall.

    Parameters
    ----------
    sal : (H, W) float ndarray
        Saliency map.
    factor : float, default 2
        Multiple of the mean (Achanta et al. 2009).

    Returns
    -------
    float
    """
    sal = as_map(sal)
    return float(min(factor * float(sal.mean(dtype=np.float64)), float(sal.max())))


def adaptive_threshold(sal: np.ndarray, factor: float = 2.0) -> np.ndarray:
    """Binarise a saliency map at ``factor`` x its mean (Achanta et al. 2009).

    ``mask = sal >= min(factor * mean(sal), max(sal))`` (see :func:`adaptive_level`).
    An all-zero map gives an empty mask.

    Parameters
    ----------
    sal : (H, W) float ndarray
        Saliency map, usually in [0, 1].
    factor : float, default 2

    Returns
    -------
    (H, W) bool ndarray

    Raises
    ------
    curiosa.ImageError
        If ``sal`` is not a finite 2-D numeric array.
    """
    sal = as_map(sal)
    if float(sal.max()) <= 0.0:
        return np.zeros(sal.shape, bool)
    return sal >= np.float32(adaptive_level(sal, factor))


def _segmenter(name: str) -> Callable[[np.ndarray], np.ndarray]:
    from . import segmenters

    if name == "meanshift":
        return segmenters.mean_shift
    if name == "felzenszwalb":
        return segmenters.felzenszwalb
    if name == "slic":
        return segmenters.slic
    if name == "curiosa":
        from ..segmentation import segment

        return segment
    from ..errors import ParameterError

    raise ParameterError(
        f"unknown segmentation {name!r}; choose 'meanshift', 'felzenszwalb', 'slic', "
        "'curiosa' or pass a label image"
    )


def segment_threshold(
    image: np.ndarray,
    sal: np.ndarray,
    segmentation: str | np.ndarray = "meanshift",
    factor: float = 2.0,
) -> np.ndarray:
    """Objects from a saliency map by segmentation + adaptive threshold (Achanta 2009).

    The image is segmented (by default mean shift: :func:`curiosa.peers.mean_shift`);
    every segment whose mean saliency is at least ``min(factor * mean(sal), max(sal))`` is
    kept. With :func:`curiosa.peers.frequency_tuned` this is the thesis's peer pipeline
    (§3.4.3: 45 ms for the map plus 2900 ms of mean shift per 320x240 image in 2012).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image the map was computed from.
    sal : (H, W) float ndarray
        Saliency map of ``image``.
    segmentation : {"meanshift", "felzenszwalb", "slic", "curiosa"} or (H, W) int ndarray
        Segmenter to use, or a precomputed label image.
    factor : float, default 2

    Returns
    -------
    (H, W) bool ndarray
        Union of the kept segments.

    Raises
    ------
    curiosa.ImageError
        Bad image or map, or shapes that disagree.
    curiosa.ParameterError
        Unknown segmentation name.
    """
    img = as_rgb_image(image)
    smap = as_map(sal, img.shape[:2])
    if isinstance(segmentation, np.ndarray):
        labels = as_labels(segmentation, img.shape[:2])
    else:
        labels = _segmenter(str(segmentation))(img)
    if float(smap.max()) <= 0.0:
        return np.zeros(smap.shape, bool)
    flat = labels.ravel()
    n = int(flat.max()) + 1
    cnt = np.bincount(flat, minlength=n)
    mean = np.bincount(flat, weights=smap.ravel(), minlength=n) / np.maximum(cnt, 1)
    keep = mean >= adaptive_level(smap, factor) * (1.0 - 1e-6)
    return keep[labels]
