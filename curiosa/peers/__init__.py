"""Peer methods that curiosa is compared with (speed benchmark, saliency evaluation).

Saliency maps, each ``(image) -> (H, W) float32 in [0, 1]``:

- :func:`frequency_tuned` — Achanta et al. 2009 (FT), the thesis's peer.
- :func:`spectral_residual` — Hou & Zhang 2007 (OpenCV).
- :func:`fine_grained` — Montabone & Soto 2010 (OpenCV).
- :func:`histogram_contrast` — Cheng et al. 2011 (HC).
- :func:`region_contrast` — Cheng et al. 2011 (RC).
- :func:`minimum_barrier` — Zhang et al. 2015 (MB+).

From a map to objects: :func:`adaptive_threshold` (2 x mean) and
:func:`segment_threshold` (segments whose mean saliency passes 2 x mean; with mean shift
and FT, the thesis's peer pipeline).

Segmentations, each ``(image) -> (H, W) int32 labels``: :func:`felzenszwalb`,
:func:`slic`, :func:`mean_shift` (and :func:`mean_shift_filter`, the filtering alone).

``PEERS`` maps a method name to its map function and ``SEGMENTERS`` a name to its
segmentation, so a runner can iterate them; ``LABELS`` gives display names.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .binarize import adaptive_level, adaptive_threshold, segment_threshold
from .contrast import histogram_contrast, minimum_barrier, region_contrast
from .frequency import fine_grained, frequency_tuned, spectral_residual
from .segmenters import felzenszwalb, mean_shift, mean_shift_filter, slic

PEERS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "frequency_tuned": frequency_tuned,
    "spectral_residual": spectral_residual,
    "fine_grained": fine_grained,
    "histogram_contrast": histogram_contrast,
    "region_contrast": region_contrast,
    "minimum_barrier": minimum_barrier,
}

SEGMENTERS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "felzenszwalb": felzenszwalb,
    "slic": slic,
    "meanshift": mean_shift,
}

LABELS: dict[str, str] = {
    "frequency_tuned": "FT (Achanta 2009)",
    "spectral_residual": "SR (Hou 2007, OpenCV)",
    "fine_grained": "FG (Montabone 2010, OpenCV)",
    "histogram_contrast": "HC (Cheng 2011)",
    "region_contrast": "RC (Cheng 2011)",
    "minimum_barrier": "MB+ (Zhang 2015)",
    "felzenszwalb": "Felzenszwalb (skimage)",
    "slic": "SLIC (skimage)",
    "meanshift": "mean shift (OpenCV)",
}

__all__ = [
    "LABELS",
    "PEERS",
    "SEGMENTERS",
    "adaptive_level",
    "adaptive_threshold",
    "felzenszwalb",
    "fine_grained",
    "frequency_tuned",
    "histogram_contrast",
    "mean_shift",
    "mean_shift_filter",
    "minimum_barrier",
    "region_contrast",
    "segment_threshold",
    "slic",
    "spectral_residual",
]
