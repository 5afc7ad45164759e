"""Segmentation peers: graph-based (Felzenszwalb–Huttenlocher), SLIC superpixels and
mean shift, with parameters suited to 300–640 px images.

Each returns an (H, W) int32 label image with labels 0 .. n-1.
"""

from __future__ import annotations

import cv2
import numba
import numpy as np
from skimage.segmentation import felzenszwalb as _sk_felzenszwalb
from skimage.segmentation import slic as _sk_slic

from ._common import as_rgb_image


def felzenszwalb(
    image: np.ndarray, scale: float = 100.0, sigma: float = 0.5, min_size: int | None = None
) -> np.ndarray:
    """Felzenszwalb & Huttenlocher (2004) graph-based segmentation (scikit-image).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    scale : float, default 100
        The algorithm's k on the 0–255 colour scale: larger gives larger regions.
    sigma : float, default 0.5
        Gaussian pre-smoothing.
    min_size : int, optional
        Smallest region in pixels; default 50 px at 320x240, scaled with the area.

    Returns
    -------
    (H, W) int32 ndarray
        Labels 0 .. n-1; a uniform image gives one region.
    """
    img = as_rgb_image(image)
    h, w = img.shape[:2]
    if min_size is None:
        min_size = max(5, int(round(50.0 * h * w / (320.0 * 240.0))))
    return _sk_felzenszwalb(img, scale=scale, sigma=sigma, min_size=min_size).astype(np.int32)


def slic(image: np.ndarray, n_segments: int = 300, compactness: float = 10.0) -> np.ndarray:
    """SLIC superpixels (Achanta et al. 2012, scikit-image), in CIE L*a*b*.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    n_segments : int, default 300
        Approximate number of superpixels.
    compactness : float, default 10
        Balance of colour and space (larger gives squarer superpixels).

    Returns
    -------
    (H, W) int32 ndarray
        Labels 0 .. n-1. SLIC tiles even a uniform image into about ``n_segments``
        superpixels: it over-segments by design.
    """
    img = as_rgb_image(image)
    lab = _sk_slic(img, n_segments=n_segments, compactness=compactness, start_label=0)
    return lab.astype(np.int32)


def mean_shift_filter(
    image: np.ndarray, spatial_radius: int = 7, color_radius: float = 10.0, max_level: int = 1
) -> np.ndarray:
    """OpenCV mean-shift filtering (``cv2.pyrMeanShiftFiltering``), the thesis's
    segmentation peer (Comaniciu & Meer 2002; Achanta 2009 used EDISON with the same
    bandwidths, spatial 7 and range 10).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    spatial_radius : int, default 7
        Spatial window radius (pixels).
    color_radius : float, default 10
        Colour window radius (0–255 RGB units).
    max_level : int, default 1
        Levels of the Gaussian pyramid OpenCV uses to speed the filtering up (its
        default; 0 filters at full resolution only, slower).

    Returns
    -------
    (H, W, 3) uint8 ndarray
        Each pixel replaced by the colour of the mode it converged to.
    """
    img = as_rgb_image(image)
    bgr = np.ascontiguousarray(img[:, :, ::-1])
    out = cv2.pyrMeanShiftFiltering(bgr, spatial_radius, color_radius, maxLevel=max_level)
    return np.ascontiguousarray(out[:, :, ::-1])


@numba.njit(cache=True, nogil=True)
def _find(parent, i):  # pragma: no cover - compiled
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@numba.njit(cache=True, nogil=True)
def _union(parent, size, i, j):  # pragma: no cover - compiled
    ri = _find(parent, i)
    rj = _find(parent, j)
    if ri == rj:
        return
    if size[ri] < size[rj]:
        ri, rj = rj, ri
    parent[rj] = ri
    size[ri] += size[rj]


@numba.njit(cache=True, nogil=True)
def _label_modes(img, tol, min_size, max_iter):  # pragma: no cover - compiled
    """Regions of a mean-shift-filtered image, dense labels in raster order.

    4-adjacent pixels whose filtered colours lie within ``tol`` (Euclidean, 0–255 RGB)
    are joined; then, up to ``max_iter`` sweeps, every region smaller than ``min_size``
    is merged into the adjacent region of nearest mean colour.
    """
    h, w, _ = img.shape
    n = h * w
    parent = np.arange(n, dtype=np.int64)
    size = np.ones(n, np.int64)
    tol2 = tol * tol
    for y in range(h):
        for x in range(w):
            i = y * w + x
            for k in range(2):
                if k == 0:
                    if x == 0:
                        continue
                    ny, nx = y, x - 1
                else:
                    if y == 0:
                        continue
                    ny, nx = y - 1, x
                d = 0.0
                for c in range(3):
                    dc = float(img[y, x, c]) - float(img[ny, nx, c])
                    d += dc * dc
                if d <= tol2:
                    _union(parent, size, i, ny * w + nx)
    if min_size > 1:
        csum = np.zeros((n, 3), np.float64)
        for y in range(h):
            for x in range(w):
                r = _find(parent, y * w + x)
                for c in range(3):
                    csum[r, c] += img[y, x, c]
        best = np.full(n, -1, np.int64)
        bestd = np.full(n, np.inf)
        for _ in range(max_iter):
            best[:] = -1
            bestd[:] = np.inf
            any_small = False
            for y in range(h):
                for x in range(w):
                    i = y * w + x
                    for k in range(2):
                        if k == 0:
                            if x == 0:
                                continue
                            j = i - 1
                        else:
                            if y == 0:
                                continue
                            j = i - w
                        ri = _find(parent, i)
                        rj = _find(parent, j)
                        if ri == rj:
                            continue
                        if size[ri] >= min_size and size[rj] >= min_size:
                            continue
                        d = 0.0
                        for c in range(3):
                            dc = csum[ri, c] / size[ri] - csum[rj, c] / size[rj]
                            d += dc * dc
                        if size[ri] < min_size and d < bestd[ri]:
                            bestd[ri] = d
                            best[ri] = rj
                        if size[rj] < min_size and d < bestd[rj]:
                            bestd[rj] = d
                            best[rj] = ri
                        any_small = True
            if not any_small:
                break
            for r in range(n):
                if best[r] >= 0 and parent[r] == r and size[r] < min_size:
                    a = _find(parent, r)
                    b = _find(parent, best[r])
                    if a != b:
                        s3 = csum[a] + csum[b]
                        _union(parent, size, a, b)
                        root = _find(parent, a)
                        csum[root] = s3
    labels = np.empty((h, w), np.int32)
    remap = np.full(n, -1, np.int64)
    nxt = 0
    for y in range(h):
        for x in range(w):
            r = _find(parent, y * w + x)
            if remap[r] < 0:
                remap[r] = nxt
                nxt += 1
            labels[y, x] = remap[r]
    return labels


def mean_shift(
    image: np.ndarray,
    spatial_radius: int = 7,
    color_radius: float = 10.0,
    max_level: int = 1,
    tol: float | None = None,
    min_size: int | None = None,
) -> np.ndarray:
    """Mean-shift segmentation: :func:`mean_shift_filter`, then regions of one mode.

    After filtering, 4-adjacent pixels whose filtered colours lie within ``tol`` of each
    other are joined (EDISON fuses basins whose modes are closer than the range
    bandwidth), then regions smaller than ``min_size`` pixels are merged into the
    adjacent region of nearest mean colour (EDISON's minimum region, 20 px in Achanta
    2009).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    spatial_radius, color_radius, max_level
        See :func:`mean_shift_filter`.
    tol : float, optional
        Largest Euclidean RGB distance (0–255 units) between adjacent filtered pixels of
        one region; default ``color_radius / 2``.
    min_size : int, optional
        Smallest region; default 20 px at 320x240, scaled with the area.

    Returns
    -------
    (H, W) int32 ndarray
        Labels 0 .. n-1 in raster order; a uniform image gives one region.
    """
    img = as_rgb_image(image)
    h, w = img.shape[:2]
    if min_size is None:
        min_size = max(1, int(round(20.0 * h * w / (320.0 * 240.0))))
    filt = mean_shift_filter(img, spatial_radius, color_radius, max_level)
    tol = color_radius / 2.0 if tol is None else float(tol)
    return _label_modes(filt, tol, int(min_size), 10)
