"""Global- and region-contrast saliency peers.

- :func:`histogram_contrast` (HC) and :func:`region_contrast` (RC): Cheng, Zhang, Mitra,
  Huang & Hu, "Global contrast based salient region detection", CVPR 2011 / TPAMI 2015.
- :func:`minimum_barrier` (MB+): Zhang, Sclaroff, Lin, Shen, Price & Mech, "Minimum
  barrier salient object detection at 80 FPS", ICCV 2015.

These follow the papers (and, for HC/RC, the authors' released CmCode) with numpy /
numba; the choices the papers leave open are written down in each docstring.
"""

from __future__ import annotations

import cv2
import numba
import numpy as np
from skimage.segmentation import felzenszwalb as _sk_felzenszwalb

from ..saliency import fast_mbd  # one FastMBD kernel for curiosa and MB+
from ._common import as_rgb_image, normalize, rgb_to_lab

# --------------------------------------------------------------------------------------
# Cheng et al.: colour quantisation, HC and RC
# --------------------------------------------------------------------------------------


def _quantize(img: np.ndarray, lab: np.ndarray, levels: int = 12, coverage: float = 0.95):
    """Cheng's colour quantisation.

    Each RGB channel is quantised to ``levels`` values; the most frequent colours that
    together cover ``coverage`` of the pixels are kept (at least 10, at most 256) and every
    other colour is replaced by the nearest kept one in the quantised RGB cube.

    Returns
    -------
    idx : (H, W) int32, kept-colour index of each pixel
    colors : (n, 3) float32, mean Lab colour of each kept colour
    freq : (n,) float64, fraction of pixels of each kept colour
    """
    h, w = img.shape[:2]
    q = (img.astype(np.int32) * levels) >> 8
    code = (q[..., 0] * levels + q[..., 1]) * levels + q[..., 2]
    counts = np.bincount(code.ravel(), minlength=levels**3)
    present = np.flatnonzero(counts)
    order = present[np.argsort(-counts[present], kind="stable")]
    cum = np.cumsum(counts[order])
    n_keep = int(np.searchsorted(cum, coverage * h * w)) + 1
    n_keep = min(max(n_keep, min(10, order.size)), 256, order.size)
    kept = order[:n_keep]
    dropped = order[n_keep:]
    lut = np.zeros(levels**3, np.int32)
    lut[kept] = np.arange(n_keep, dtype=np.int32)
    if dropped.size:

        def cube(c):
            return np.stack([c // (levels * levels), (c // levels) % levels, c % levels], 1)

        d2 = ((cube(dropped)[:, None, :] - cube(kept)[None, :, :]) ** 2).sum(axis=2)
        lut[dropped] = np.argmin(d2, axis=1).astype(np.int32)
    idx = lut[code]
    flat = idx.ravel()
    n_pix = np.bincount(flat, minlength=n_keep).astype(np.float64)
    colors = np.stack(
        [np.bincount(flat, weights=lab[..., c].ravel(), minlength=n_keep) for c in range(3)], 1
    ) / np.maximum(n_pix, 1.0)[:, None]
    return idx, colors.astype(np.float32), n_pix / float(h * w)


def _pairwise(colors: np.ndarray) -> np.ndarray:
    diff = colors[:, None, :].astype(np.float64) - colors[None, :, :]
    return np.sqrt((diff * diff).sum(axis=2))


def _smooth_color_saliency(sal: np.ndarray, dist: np.ndarray, delta: float = 0.25) -> np.ndarray:
    """Cheng's colour-space smoothing: each colour's saliency becomes a weighted mean over
    its ``m = max(round(delta n), 2)`` nearest colours, weight ``T - D(c, c_i)`` with ``T``
    the sum of those distances."""
    n = sal.size
    m = min(max(int(round(n * delta)), 2), n)
    if n < 2:
        return sal
    near = np.argsort(dist, axis=1, kind="stable")[:, :m]
    dn = np.take_along_axis(dist, near, axis=1)
    total = dn.sum(axis=1, keepdims=True)
    wgt = total - dn
    out = (wgt * sal[near]).sum(axis=1) / np.maximum((m - 1) * total[:, 0], 1e-12)
    return np.where(total[:, 0] > 1e-12, out, sal)


def histogram_contrast(image: np.ndarray) -> np.ndarray:
    """Histogram-contrast saliency HC (Cheng et al. 2011).

    Colours are quantised to 12 levels per channel (keeping those covering 95 % of the
    pixels); the saliency of a colour is its frequency-weighted L*a*b* distance to all
    other colours, ``S(c) = sum_j f_j D(c, c_j)``, smoothed over its 25 % nearest colours;
    every pixel takes its colour's saliency, min–max scaled.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
        All zeros for a uniform image.
    """
    img = as_rgb_image(image)
    lab = rgb_to_lab(img)
    idx, colors, freq = _quantize(img, lab)
    dist = _pairwise(colors)
    sal = dist @ freq
    sal = _smooth_color_saliency(sal, dist)
    return normalize(sal.astype(np.float32)[idx])


def _graph_segments(img: np.ndarray, k: float, sigma: float, min_size: int) -> np.ndarray:
    labels = _sk_felzenszwalb(img, scale=k, sigma=sigma, min_size=min_size)
    return labels.astype(np.int32)


def region_contrast(image: np.ndarray, sigma_s2: float = 0.4) -> np.ndarray:
    """Region-contrast saliency RC (Cheng et al. 2011).

    The image is segmented by Felzenszwalb–Huttenlocher graph segmentation (k = 50 on
    0–255 RGB, sigma = 0.5, minimum region 200 px at 400x300, scaled with the area, as in
    the authors' code); each region keeps a histogram over the HC-quantised colours. The
    saliency of region r_k is ``sum_{i != k} exp(-D_s(r_k, r_i) / sigma_s2) w(r_i)
    D_r(r_k, r_i)``, with ``D_s`` the squared distance of the centroids (coordinates
    scaled to [0, 1]), ``w`` the region's pixel count and ``D_r`` the expected L*a*b*
    distance between the two colour histograms. The per-pixel map is blurred 3x3 and
    min–max scaled.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    sigma_s2 : float, default 0.4
        Spatial weighting strength (Cheng's sigma_s^2); larger gives farther regions
        more weight.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    img = as_rgb_image(image)
    h, w = img.shape[:2]
    lab = rgb_to_lab(img)
    idx, colors, _ = _quantize(img, lab)
    n_col = colors.shape[0]
    min_size = max(10, int(round(200.0 * h * w / (400.0 * 300.0))))
    labels = _graph_segments(img, 50.0, 0.5, min_size)
    n_reg = int(labels.max()) + 1
    if n_reg < 2:
        return np.zeros((h, w), np.float32)
    flat = labels.ravel()
    size = np.bincount(flat, minlength=n_reg).astype(np.float64)
    hist = np.bincount(flat * n_col + idx.ravel(), minlength=n_reg * n_col).astype(np.float64)
    hist = hist.reshape(n_reg, n_col) / size[:, None]
    dr = hist @ _pairwise(colors) @ hist.T
    yy, xx = np.mgrid[0:h, 0:w]
    cy = np.bincount(flat, weights=yy.ravel() / max(h - 1, 1), minlength=n_reg) / size
    cx = np.bincount(flat, weights=xx.ravel() / max(w - 1, 1), minlength=n_reg) / size
    ds = (cy[:, None] - cy[None, :]) ** 2 + (cx[:, None] - cx[None, :]) ** 2
    wgt = np.exp(-ds / sigma_s2) * size[None, :]
    np.fill_diagonal(wgt, 0.0)
    sal = (wgt * dr).sum(axis=1).astype(np.float32)
    out = cv2.GaussianBlur(sal[labels], (3, 3), 0)
    return normalize(out)


# --------------------------------------------------------------------------------------
# Zhang et al. 2015: minimum barrier distance (FastMBD, curiosa.saliency.fast_mbd) and MB+
# --------------------------------------------------------------------------------------


def _backgroundness(lab: np.ndarray, border: int) -> np.ndarray:
    """MB+ backgroundness: Mahalanobis colour distance to each of the four border strips,
    each scaled to [0, 1], summed after dropping the largest (one strip may hold the
    object)."""
    h, w = lab.shape[:2]
    flat = lab.reshape(-1, 3)
    strips = (lab[:border], lab[h - border :], lab[:, :border], lab[:, w - border :])
    maps = []
    for s in strips:
        px = s.reshape(-1, 3).astype(np.float64)
        mu = px.mean(axis=0)
        cov = np.cov(px, rowvar=False) + np.eye(3) * 1e-2
        inv = np.linalg.inv(cov).astype(np.float32)
        d = flat - mu.astype(np.float32)
        q = d @ inv
        u = np.sqrt(np.maximum(q[:, 0] * d[:, 0] + q[:, 1] * d[:, 1] + q[:, 2] * d[:, 2], 0.0))
        mx = float(u.max())
        maps.append(u / mx if mx > 0 else u)
    stack = np.stack(maps)
    return (stack.sum(axis=0) - stack.max(axis=0)).reshape(h, w)


@numba.njit(cache=True, nogil=True)
def _reconstruct_dilation(seed, mask):  # pragma: no cover - compiled
    """Grey reconstruction by dilation of ``seed`` under ``mask``, 8-connectivity
    (Vincent 1993's hybrid algorithm: two raster scans, then a FIFO propagation)."""
    h, w = mask.shape
    j = np.minimum(seed, mask)
    for y in range(h):
        for x in range(w):
            v = j[y, x]
            for dy, dx in ((0, -1), (-1, -1), (-1, 0), (-1, 1)):
                ny, nx = y + dy, x + dx
                if 0 <= ny < h and 0 <= nx < w and j[ny, nx] > v:
                    v = j[ny, nx]
            j[y, x] = min(v, mask[y, x])
    cap = 4 * h * w + 1
    queue = np.empty(cap, np.int64)
    head = 0
    tail = 0
    for y in range(h - 1, -1, -1):
        for x in range(w - 1, -1, -1):
            v = j[y, x]
            for dy, dx in ((0, 1), (1, 1), (1, 0), (1, -1)):
                ny, nx = y + dy, x + dx
                if 0 <= ny < h and 0 <= nx < w and j[ny, nx] > v:
                    v = j[ny, nx]
            v = min(v, mask[y, x])
            j[y, x] = v
            for dy, dx in ((0, 1), (1, 1), (1, 0), (1, -1)):
                ny, nx = y + dy, x + dx
                if 0 <= ny < h and 0 <= nx < w and j[ny, nx] < v and j[ny, nx] < mask[ny, nx]:
                    queue[tail] = y * w + x
                    tail = (tail + 1) % cap
                    break
    while head != tail:
        p = queue[head]
        head = (head + 1) % cap
        y = p // w
        x = p - y * w
        v = j[y, x]
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                ny, nx = y + dy, x + dx
                if (dy or dx) and 0 <= ny < h and 0 <= nx < w:
                    if j[ny, nx] < v and j[ny, nx] != mask[ny, nx]:
                        j[ny, nx] = min(v, mask[ny, nx])
                        queue[tail] = ny * w + nx
                        tail = (tail + 1) % cap
    return j


def _reconstruct(seed: np.ndarray, mask: np.ndarray, dilation: bool) -> np.ndarray:
    """Morphological reconstruction by dilation (of ``seed`` under ``mask``) or by
    erosion (over ``mask``, through negation)."""
    seed = np.ascontiguousarray(seed, np.float32)
    mask = np.ascontiguousarray(mask, np.float32)
    if dilation:
        return _reconstruct_dilation(seed, mask)
    return -_reconstruct_dilation(-seed, -mask)


def minimum_barrier(image: np.ndarray, size: int = 300, passes: int = 3) -> np.ndarray:
    """Minimum-barrier saliency MB+ (Zhang et al. 2015).

    On the image resized to ``size`` px long side: the minimum barrier distance (FastMBD,
    ``passes`` alternating raster scans) from the image border in each L*a*b* channel,
    summed; plus the backgroundness map (Mahalanobis distance to the border strips, width
    5 % of the short side); then the paper's post-processing: morphological smoothing
    (opening then closing by reconstruction, structuring element of side
    ``50 sqrt(mean map)`` px), centre bias (multiplied by a Gaussian of sigma one third of
    each side; the paper's exact form is not given) and contrast enhancement by a sigmoid
    ``1 / (1 + exp(-10 (x - tau)))`` with tau Otsu's threshold. Resized back and min–max
    scaled.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    size : int, default 300
        Long side at which the map is computed.
    passes : int, default 3
        Raster scans of FastMBD.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    img = as_rgb_image(image)
    h0, w0 = img.shape[:2]
    scale = min(1.0, size / max(h0, w0))
    if scale < 1.0:
        dsize = (max(3, round(w0 * scale)), max(3, round(h0 * scale)))
        small = cv2.resize(img, dsize, interpolation=cv2.INTER_AREA)
    else:
        small = img
    h, w = small.shape[:2]
    if h < 3 or w < 3:
        return np.zeros((h0, w0), np.float32)
    lab = rgb_to_lab(small)
    mbd = np.zeros((h, w), np.float32)
    for c in range(3):
        mbd += fast_mbd(np.ascontiguousarray(lab[..., c]), passes)
    border = max(1, int(round(0.05 * min(h, w))))
    sal = normalize(mbd) + normalize(_backgroundness(lab, border).astype(np.float32))
    sal = normalize(sal)
    # morphological smoothing by reconstruction
    side = int(round(50.0 * np.sqrt(float(sal.mean())) * min(1.0, max(h, w) / 300.0)))
    if side >= 3 and float(sal.max()) > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (side, side))
        sal = _reconstruct(cv2.erode(sal, kernel), sal, dilation=True)
        sal = _reconstruct(cv2.dilate(sal, kernel), sal, dilation=False)
    # centre bias
    gy = np.exp(-((np.arange(h) - (h - 1) / 2.0) ** 2) / (2.0 * (h / 3.0) ** 2))
    gx = np.exp(-((np.arange(w) - (w - 1) / 2.0) ** 2) / (2.0 * (w / 3.0) ** 2))
    sal = normalize(sal * np.outer(gy, gx).astype(np.float32))
    # contrast enhancement
    sal8 = (sal * 255.0).astype(np.uint8)
    tau, _ = cv2.threshold(sal8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    sal = (1.0 / (1.0 + np.exp(-10.0 * (sal - tau / 255.0)))).astype(np.float32)
    if (h, w) != (h0, w0):
        sal = cv2.resize(sal, (w0, h0), interpolation=cv2.INTER_LINEAR)
    return normalize(sal)
