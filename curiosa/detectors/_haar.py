"""Numba kernels of the Viola-Jones trainer: integral images, Haar-like features, stumps.

Every kernel reproduces the arithmetic of OpenCV's ``HaarEvaluator`` and
``predictOrderedStump`` (``modules/objdetect/src/cascadedetect.{hpp,cpp}``) so that what is
learned here is what ``cv2.CascadeClassifier`` computes:

* the rectangle sums are integers read from an integral image;
* a feature value is ``float32(w0 * s0) + float32(w1 * s1) [+ float32(w2 * s2)]`` in single
  precision, multiplied by the window's ``varianceNormFactor``;
* ``varianceNormFactor = float32(1 / sqrt(area * sqsum - sum**2))`` over the window shrunk
  by one pixel on every side (``normrect = (1, 1, W - 2, H - 2)``); a window with
  ``area * varianceNormFactor >= 0.1`` (a grey-level standard deviation of 10 or less) or a
  non-positive ``area * sqsum - sum**2`` is rejected before any stage runs;
* a stump adds ``left`` when ``value < threshold`` and ``right`` otherwise; the stage sum is
  accumulated in double precision and the window is rejected when it is below
  ``float32(stageThreshold) - 1e-5f``.
"""

from __future__ import annotations

import numba
import numpy as np

#: OpenCV's ``THRESHOLD_EPS`` subtracted from every stage threshold when a cascade is read.
THRESHOLD_EPS = np.float32(1e-5)


# --------------------------------------------------------------------------- integral images


@numba.njit(cache=True)
def integral_image(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integral image and integral of squares of a 2-D uint8 image.

    ``ii[y, x]`` is the sum of ``img[:y, :x]`` (an extra row and column of zeros in front,
    as ``cv2.integral``), computed with the two recurrences of thesis Eq. (19).

    Parameters
    ----------
    img : (H, W) uint8 ndarray

    Returns
    -------
    ii : (H + 1, W + 1) int32 ndarray
    sq : (H + 1, W + 1) int64 ndarray
        Integral of the squared pixels.
    """
    h, w = img.shape
    ii = np.zeros((h + 1, w + 1), np.int32)
    sq = np.zeros((h + 1, w + 1), np.int64)
    for y in range(h):
        s = 0
        s2 = 0
        for x in range(w):
            v = np.int64(img[y, x])
            s += v
            s2 += v * v
            ii[y + 1, x + 1] = ii[y, x + 1] + s
            sq[y + 1, x + 1] = sq[y, x + 1] + s2
    return ii, sq


@numba.njit(cache=True, parallel=True)
def integral_batch(patches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integral images of a stack of (N, H, W) uint8 patches -> ((N, H+1, W+1) int32, int64)."""
    n, h, w = patches.shape
    ii = np.zeros((n, h + 1, w + 1), np.int32)
    sq = np.zeros((n, h + 1, w + 1), np.int64)
    for i in numba.prange(n):
        a, b = integral_image(patches[i])
        ii[i] = a
        sq[i] = b
    return ii, sq


@numba.njit(cache=True, inline="always")
def _rect_sum(ii: np.ndarray, x: int, y: int, w: int, h: int) -> np.int64:
    return (
        np.int64(ii[y, x])
        - np.int64(ii[y, x + w])
        - np.int64(ii[y + h, x])
        + np.int64(ii[y + h, x + w])
    )


@numba.njit(cache=True, inline="always")
def _norm_factor(ii: np.ndarray, sq: np.ndarray, x: int, y: int, ww: int, wh: int):
    """OpenCV's ``setWindow``: (varianceNormFactor as float32, window accepted)."""
    s = _rect_sum(ii, x + 1, y + 1, ww - 2, wh - 2)
    s2 = _rect_sum(sq, x + 1, y + 1, ww - 2, wh - 2) & np.int64(0xFFFFFFFF)
    area = float((ww - 2) * (wh - 2))
    nf = area * float(s2) - float(s) * float(s)
    if nf > 0.0:
        vnf = np.float32(1.0 / np.sqrt(nf))
        return vnf, area * float(vnf) < 0.1
    return np.float32(1.0), False


@numba.njit(cache=True)
def norm_factors(ii: np.ndarray, sq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Variance-normalisation factors of whole patches, as OpenCV's detector computes them.

    Parameters
    ----------
    ii, sq : (N, H+1, W+1) ndarrays
        From :func:`integral_batch`.

    Returns
    -------
    vnf : (N,) float32 ndarray
    ok : (N,) bool ndarray
        False where OpenCV rejects the window outright (flat: grey std <= 10).
    """
    n = ii.shape[0]
    wh = ii.shape[1] - 1
    ww = ii.shape[2] - 1
    vnf = np.empty(n, np.float32)
    ok = np.empty(n, np.bool_)
    for i in range(n):
        v, k = _norm_factor(ii[i], sq[i], 0, 0, ww, wh)
        vnf[i] = v
        ok[i] = k
    return vnf, ok


# --------------------------------------------------------------------------- Haar features


def generate_features(width: int, height: int, mode: str = "BASIC") -> tuple[np.ndarray, ...]:
    """Upright Haar-like features of a window, in OpenCV ``traincascade`` order and weights.

    BASIC: two-rectangle horizontal and vertical, three-rectangle horizontal and vertical
    and the four-rectangle (diagonal) feature; CORE adds the four-wide horizontal/vertical
    and the centre-surround feature. Each is one rectangle of weight -1 covering the whole
    feature plus inner rectangles of weight +2, +3 (or +4, +9), exactly as
    ``CvHaarEvaluator::generateFeatures`` writes them.

    Parameters
    ----------
    width, height : int
        Window size in pixels.
    mode : {"BASIC", "CORE"}

    Returns
    -------
    rects : (F, 3, 4) int32 ndarray
        ``x, y, w, h`` of up to three rectangles (unused ones are zero).
    weights : (F, 3) float32 ndarray
        Rectangle weights (zero for an unused rectangle).
    """
    if mode not in ("BASIC", "CORE"):
        raise ValueError(f"mode must be 'BASIC' or 'CORE', not {mode!r}")
    rects: list[tuple] = []
    weights: list[tuple] = []
    W, H = width, height

    def add(r: list[tuple[int, int, int, int, float]]) -> None:
        rr = [(a, b, c, d) for a, b, c, d, _ in r] + [(0, 0, 0, 0)] * (3 - len(r))
        ww = [e for *_, e in r] + [0.0] * (3 - len(r))
        rects.append(rr)
        weights.append(ww)

    for x in range(W):
        for y in range(H):
            for dx in range(1, W + 1):
                for dy in range(1, H + 1):
                    if x + dx * 2 <= W and y + dy <= H:
                        add([(x, y, dx * 2, dy, -1.0), (x + dx, y, dx, dy, 2.0)])
                    if x + dx <= W and y + dy * 2 <= H:
                        add([(x, y, dx, dy * 2, -1.0), (x, y + dy, dx, dy, 2.0)])
                    if x + dx * 3 <= W and y + dy <= H:
                        add([(x, y, dx * 3, dy, -1.0), (x + dx, y, dx, dy, 3.0)])
                    if x + dx <= W and y + dy * 3 <= H:
                        add([(x, y, dx, dy * 3, -1.0), (x, y + dy, dx, dy, 3.0)])
                    if mode != "BASIC":
                        if x + dx * 4 <= W and y + dy <= H:
                            add([(x, y, dx * 4, dy, -1.0), (x + dx, y, dx * 2, dy, 2.0)])
                        if x + dx <= W and y + dy * 4 <= H:
                            add([(x, y, dx, dy * 4, -1.0), (x, y + dy, dx, dy * 2, 2.0)])
                    if x + dx * 2 <= W and y + dy * 2 <= H:
                        add(
                            [
                                (x, y, dx * 2, dy * 2, -1.0),
                                (x, y, dx, dy, 2.0),
                                (x + dx, y + dy, dx, dy, 2.0),
                            ]
                        )
                    if mode != "BASIC" and x + dx * 3 <= W and y + dy * 3 <= H:
                        add([(x, y, dx * 3, dy * 3, -1.0), (x + dx, y + dy, dx, dy, 9.0)])
    return np.asarray(rects, np.int32).reshape(-1, 3, 4), np.asarray(weights, np.float32)


@numba.njit(cache=True, inline="always")
def _feature(ii: np.ndarray, x0: int, y0: int, r: np.ndarray, w: np.ndarray) -> np.float32:
    """OpenCV's ``OptFeature::calc`` (before normalisation), in single precision."""
    ret = np.float32(w[0] * np.float32(_rect_sum(ii, x0 + r[0, 0], y0 + r[0, 1], r[0, 2], r[0, 3])))
    ret = ret + np.float32(
        w[1] * np.float32(_rect_sum(ii, x0 + r[1, 0], y0 + r[1, 1], r[1, 2], r[1, 3]))
    )
    if w[2] != np.float32(0.0):
        ret = ret + np.float32(
            w[2] * np.float32(_rect_sum(ii, x0 + r[2, 0], y0 + r[2, 1], r[2, 2], r[2, 3]))
        )
    return ret


@numba.njit(cache=True, parallel=True)
def feature_values(
    ii: np.ndarray, vnf: np.ndarray, rects: np.ndarray, weights: np.ndarray, idx: np.ndarray
) -> np.ndarray:
    """Normalised values of features ``idx`` on every patch.

    Parameters
    ----------
    ii : (N, H+1, W+1) int32 ndarray
    vnf : (N,) float32 ndarray
    rects, weights : from :func:`generate_features`
    idx : (K,) int ndarray
        Feature indices.

    Returns
    -------
    (K, N) float32 ndarray
        Exactly the values ``cv2.CascadeClassifier`` computes for these windows.
    """
    k = idx.shape[0]
    n = ii.shape[0]
    out = np.empty((k, n), np.float32)
    blk = 128  # samples per block: their integral images stay in cache
    nb = (n + blk - 1) // blk
    for b in numba.prange(nb):
        i0 = b * blk
        i1 = min(n, i0 + blk)
        for j in range(k):
            f = idx[j]
            r = rects[f]
            w = weights[f]
            for i in range(i0, i1):
                out[j, i] = _feature(ii[i], 0, 0, r, w) * vnf[i]
    return out


# --------------------------------------------------------------------------- binned stumps


@numba.njit(cache=True, parallel=True)
def bin_features(
    values: np.ndarray, sample: np.ndarray, n_bins: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quantise every feature's values into at most ``n_bins`` (<= 256) ordered bins.

    Bin edges are float32 mid-points between consecutive distinct quantiles of the values
    on ``sample``; ``bin(v) = #edges <= v``, so ``bin(v) < k`` exactly when
    ``v < edges[k - 1]``: a split learned on bins is the stump ``value < threshold``.

    Returns
    -------
    bins : (K, N) uint8 ndarray
    edges : (K, n_bins - 1) float32 ndarray
    n_edges : (K,) int32 ndarray
    """
    k, n = values.shape
    m = sample.shape[0]
    bins = np.zeros((k, n), np.uint8)
    edges = np.zeros((k, n_bins - 1), np.float32)
    n_edges = np.zeros(k, np.int32)
    for j in numba.prange(k):
        sub = np.sort(values[j, sample])
        ne = 0
        for b in range(1, n_bins):
            p = (b * m) // n_bins
            if p <= 0 or p >= m:
                continue
            a = sub[p - 1]
            c = sub[p]
            if c > a:
                e = np.float32(a + (c - a) * np.float32(0.5))
                if e <= a:
                    e = c
                if ne == 0 or e > edges[j, ne - 1]:
                    edges[j, ne] = e
                    ne += 1
        n_edges[j] = ne
        for i in range(n):
            v = values[j, i]
            lo = 0
            hi = ne
            while lo < hi:  # number of edges <= v
                mid = (lo + hi) >> 1
                if edges[j, mid] <= v:
                    lo = mid + 1
                else:
                    hi = mid
            bins[j, i] = lo
    return bins, edges, n_edges


@numba.njit(cache=True, parallel=True)
def best_stumps(
    bins: np.ndarray, n_edges: np.ndarray, y: np.ndarray, w: np.ndarray, active: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The best Gentle-AdaBoost regression stump of every binned feature.

    A stump predicts ``left = S_l / W_l`` below its threshold and ``right = S_r / W_r``
    above (``S`` the weighted sum of labels, ``W`` of weights on that side); the best
    split maximises ``S_l**2 / W_l + S_r**2 / W_r``, i.e. minimises the weighted squared
    error ``sum w (y - f(x))**2``.

    Parameters
    ----------
    bins : (K, N) uint8 ndarray
    n_edges : (K,) int32 ndarray
    y : (N,) float64 ndarray
        Labels in {-1, +1}.
    w : (N,) float64 ndarray
        Sample weights.
    active : (M,) int64 ndarray
        Indices of the samples taking part.

    Returns
    -------
    gain, left, right : (K,) float64 ndarrays
    split : (K,) int32 ndarray
        ``k`` such that the stump's threshold is ``edges[j, k - 1]`` (0: no split).
    """
    kf = bins.shape[0]
    gain = np.full(kf, -1.0)
    split = np.zeros(kf, np.int32)
    left = np.zeros(kf)
    right = np.zeros(kf)
    eps = 1e-12
    for j in numba.prange(kf):
        hw = np.zeros(256)
        hs = np.zeros(256)
        for t in range(active.shape[0]):
            i = active[t]
            b = bins[j, i]
            hw[b] += w[i]
            hs[b] += w[i] * y[i]
        tw = 0.0
        ts = 0.0
        for b in range(256):
            tw += hw[b]
            ts += hs[b]
        lw = 0.0
        ls = 0.0
        best = -1.0
        bk = 0
        for k in range(1, n_edges[j] + 1):
            lw += hw[k - 1]
            ls += hs[k - 1]
            rw = tw - lw
            rs = ts - ls
            if lw < eps or rw < eps:
                continue
            g = ls * ls / lw + rs * rs / rw
            if g > best:
                best = g
                bk = k
        gain[j] = best
        split[j] = bk
        if bk > 0:
            lw = 0.0
            ls = 0.0
            for b in range(bk):
                lw += hw[b]
                ls += hs[b]
            left[j] = ls / lw
            right[j] = (ts - ls) / (tw - lw)
    return gain, left, right, split


# --------------------------------------------------------------------------- cascade


@numba.njit(cache=True, inline="always")
def _run_cascade(
    ii, sq, x, y, ww, wh, rects, weights, feat, thr, lv, rv, stage_end, stage_thr, n_stages
) -> int:
    """Stages passed by the window at (x, y): ``n_stages`` = accepted, -1 = flat window."""
    vnf, ok = _norm_factor(ii, sq, x, y, ww, wh)
    if not ok:
        return -1
    start = 0
    for s in range(n_stages):
        tot = 0.0
        for t in range(start, stage_end[s]):
            f = feat[t]
            v = _feature(ii, x, y, rects[f], weights[f]) * vnf
            if v < thr[t]:
                tot += float(lv[t])
            else:
                tot += float(rv[t])
        if tot < float(stage_thr[s]):
            return s
        start = stage_end[s]
    return n_stages


@numba.njit(cache=True, parallel=True)
def cascade_patches(ii, sq, rects, weights, feat, thr, lv, rv, stage_end, stage_thr, n_stages):
    """Number of stages each (N, H+1, W+1) integral patch passes (-1: rejected as flat)."""
    n = ii.shape[0]
    wh = ii.shape[1] - 1
    ww = ii.shape[2] - 1
    out = np.empty(n, np.int32)
    for i in numba.prange(n):
        out[i] = _run_cascade(ii[i], sq[i], 0, 0, ww, wh, rects, weights, feat, thr, lv, rv,
                              stage_end, stage_thr, n_stages)
    return out


@numba.njit(cache=True, parallel=True)
def cascade_positions(
    ii, sq, xs, ys, ww, wh, rects, weights, feat, thr, lv, rv, stage_end, stage_thr, n_stages
):
    """Number of stages passed by the windows at (xs[i], ys[i]) of one integral image."""
    n = xs.shape[0]
    out = np.empty(n, np.int32)
    for i in numba.prange(n):
        out[i] = _run_cascade(ii, sq, xs[i], ys[i], ww, wh, rects, weights, feat, thr, lv, rv,
                              stage_end, stage_thr, n_stages)
    return out


@numba.njit(cache=True)
def stage_scores(ii, sq, rects, weights, feat, thr, lv, rv) -> np.ndarray:
    """Sum of the stumps (one stage) on every integral patch, accumulated as OpenCV does."""
    n = ii.shape[0]
    wh = ii.shape[1] - 1
    ww = ii.shape[2] - 1
    out = np.zeros(n)
    for i in range(n):
        vnf, _ = _norm_factor(ii[i], sq[i], 0, 0, ww, wh)
        tot = 0.0
        for t in range(feat.shape[0]):
            f = feat[t]
            v = _feature(ii[i], 0, 0, rects[f], weights[f]) * vnf
            tot += float(lv[t]) if v < thr[t] else float(rv[t])
        out[i] = tot
    return out


@numba.njit(cache=True)
def opencv_scan(
    ii, sq, ww, wh, step, rects, weights, feat, thr, lv, rv, stage_end, stage_thr, n_stages
):
    """The windows ``CascadeClassifier.detectMultiScale`` accepts at scale 1 (no grouping).

    Columns ``x = 0, step, ...`` with ``x < W + 1 - ww`` (OpenCV's working width) and rows
    ``y = 0, step, ...`` up to OpenCV's stripe coverage: ``nstripes = ceil(working width /
    32)`` stripes of ``max((working height // step + nstripes - 1) // nstripes, 1) * step``
    rows, clipped to the working height ``H + 1 - wh`` (so the last row is sometimes left
    out, as OpenCV does). And OpenCV's shortcut: after a window rejected by the first stage
    the next column is skipped.

    Returns
    -------
    (M, 2) int32 ndarray of (x, y)
    """
    h = ii.shape[0] - 1
    w = ii.shape[1] - 1
    szw_w = w + 1 - ww
    szw_h = h + 1 - wh
    out = []
    if szw_w <= 1 or szw_h <= 1:
        return np.empty((0, 2), np.int32)
    nstripes = (szw_w + 31) // 32
    stripe = max((szw_h // step + nstripes - 1) // nstripes, 1) * step
    y_end = min(nstripes * stripe, szw_h)
    for y in range(0, y_end, step):
        x = 0
        while x < szw_w:
            r = _run_cascade(ii, sq, x, y, ww, wh, rects, weights, feat, thr, lv, rv,
                             stage_end, stage_thr, n_stages)
            if r == n_stages:
                out.append((x, y))
            if r == 0 and n_stages > 0:
                x += step
            x += step
    res = np.empty((len(out), 2), np.int32)
    for i in range(len(out)):
        res[i, 0] = out[i][0]
        res[i, 1] = out[i][1]
    return res


@numba.njit(cache=True, parallel=True)
def scan_level(
    ii, sq, ww, wh, step, ox, oy, rects, weights, feat, thr, lv, rv, stage_end, stage_thr, n_stages
):
    """Pass flags of every window on the grid ``(ox + i * step, oy + j * step)`` of an image.

    Returns
    -------
    (ny, nx) bool ndarray
        True where the window passes all ``n_stages`` stages.
    """
    h = ii.shape[0] - 1
    w = ii.shape[1] - 1
    nx = max(0, (w - ww - ox) // step + 1)
    ny = max(0, (h - wh - oy) // step + 1)
    out = np.zeros((ny, nx), np.bool_)
    for j in numba.prange(ny):
        y = oy + j * step
        for i in range(nx):
            r = _run_cascade(ii, sq, ox + i * step, y, ww, wh, rects, weights, feat, thr, lv, rv,
                             stage_end, stage_thr, n_stages)
            out[j, i] = r == n_stages
    return out


@numba.njit(cache=True, nogil=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def _similar(r, i, j, eps):
    """OpenCV's ``SimilarRects``: every side within ``eps`` of the smaller sizes."""
    delta = eps * (min(r[i, 2], r[j, 2]) + min(r[i, 3], r[j, 3])) * 0.5
    return (abs(r[i, 0] - r[j, 0]) <= delta and abs(r[i, 1] - r[j, 1]) <= delta
            and abs(r[i, 0] + r[i, 2] - r[j, 0] - r[j, 2]) <= delta
            and abs(r[i, 1] + r[i, 3] - r[j, 1] - r[j, 3]) <= delta)


@numba.njit(cache=True, nogil=True)
def group_rectangles_kernel(r, group_threshold, eps):
    """``cv2.groupRectangles(r, group_threshold, eps)`` (OpenCV's objdetect: partition by
    ``SimilarRects``, the mean rectangle of each class of more than ``group_threshold``,
    classes inside a stronger one dropped), with the similar pairs looked for in a grid
    instead of among all pairs. ``r``: (n, 4) int64 x, y, w, h. Returns (m, 4) int64
    rectangles and (m,) int64 weights, in OpenCV's order.

    Two similar rectangles are no farther apart in x or y than the reach
    ``eps (w + h) / 2`` of either, and their sizes ``w + h`` differ by at most the factor
    ``1 + 2 eps``. So the rectangles are binned by size (``w + h`` in bins of that
    ratio), each bin into square cells as wide as its largest reach, and a rectangle is
    compared only with those of the neighbouring cells of its own and the next bins. A weak
    cascade's tens of thousands of windows cover the frame at every scale; the sweep
    along x used until session 26 compared each with every window of its column."""
    n = r.shape[0]
    if group_threshold <= 0 or n == 0:
        return r.copy(), np.ones(n, np.int64)
    parent = np.arange(n)
    x0 = r[:, 0].min()
    y0 = r[:, 1].min()
    # size bins of ratio 1 + 2 eps: a similar rectangle is in the same bin or the next
    q = np.log(1.0 + 2.0 * max(eps, 1e-3))
    level = np.empty(n, np.int64)
    for i in range(n):
        level[i] = np.int64(np.floor(np.log(max(1, r[i, 2] + r[i, 3])) / q))
    l0 = level.min()
    n_levels = level.max() - l0 + 1
    cell = np.ones(n_levels, np.int64)
    for i in range(n):
        c = np.int64(np.ceil(eps * (r[i, 2] + r[i, 3]) * 0.5))
        if c > cell[level[i] - l0]:
            cell[level[i] - l0] = c
    gw = np.empty(n_levels, np.int64)
    gh = np.empty(n_levels, np.int64)
    base = np.zeros(n_levels + 1, np.int64)
    xs = r[:, 0].max() - x0
    ys = r[:, 1].max() - y0
    for lv in range(n_levels):
        while (xs // cell[lv] + 1) * (ys // cell[lv] + 1) > 4 * n + 64:
            cell[lv] *= 2  # wider cells stay correct; fewer keep the grid small
        gw[lv] = xs // cell[lv] + 1
        gh[lv] = ys // cell[lv] + 1
        base[lv + 1] = base[lv] + gw[lv] * gh[lv]
    key = np.empty(n, np.int64)
    for i in range(n):
        lv = level[i] - l0
        key[i] = base[lv] + ((r[i, 0] - x0) // cell[lv]) * gh[lv] + (r[i, 1] - y0) // cell[lv]
    start = np.zeros(base[n_levels] + 1, np.int64)  # counting sort by cell
    for i in range(n):
        start[key[i] + 1] += 1
    for k in range(base[n_levels]):
        start[k + 1] += start[k]
    fill = start.copy()
    members = np.empty(n, np.int64)
    for i in range(n):
        members[fill[key[i]]] = i
        fill[key[i]] += 1
    for i in range(n):
        li = level[i] - l0
        for lv in range(max(0, li - 1), min(n_levels, li + 2)):
            cx = (r[i, 0] - x0) // cell[lv]
            cy = (r[i, 1] - y0) // cell[lv]
            for gx in range(max(0, cx - 1), min(gw[lv], cx + 2)):
                for gy in range(max(0, cy - 1), min(gh[lv], cy + 2)):
                    k = base[lv] + gx * gh[lv] + gy
                    for a in range(start[k], start[k + 1]):
                        j = members[a]
                        if j > i and _similar(r, i, j, eps):
                            ri, rj = _find(parent, i), _find(parent, j)
                            if ri != rj:
                                parent[max(ri, rj)] = min(ri, rj)
    # classes numbered in the order of their first rectangle, as cv::partition does
    label = np.full(n, -1, np.int64)
    cls = np.empty(n, np.int64)
    nc = 0
    for i in range(n):
        root = _find(parent, i)
        if label[root] < 0:
            label[root] = nc
            nc += 1
        cls[i] = label[root]
    sums = np.zeros((nc, 4), np.int64)
    cnt = np.zeros(nc, np.int64)
    for i in range(n):
        for k in range(4):
            sums[cls[i], k] += r[i, k]
        cnt[cls[i]] += 1
    mean = np.empty((nc, 4), np.int64)
    for c in range(nc):
        s = np.float32(1.0) / np.float32(cnt[c])  # float, rounded to nearest even
        for k in range(4):
            mean[c, k] = np.int64(np.rint(np.float32(sums[c, k]) * s))
    out = np.empty((nc, 4), np.int64)
    weights = np.empty(nc, np.int64)
    m = 0
    for i in range(nc):
        n1 = cnt[i]
        if n1 <= group_threshold:
            continue
        inside = False
        for j in range(nc):
            n2 = cnt[j]
            if j == i or n2 <= group_threshold:
                continue
            dx = np.int64(np.rint(mean[j, 2] * eps))
            dy = np.int64(np.rint(mean[j, 3] * eps))
            if (mean[i, 0] >= mean[j, 0] - dx and mean[i, 1] >= mean[j, 1] - dy
                    and mean[i, 0] + mean[i, 2] <= mean[j, 0] + mean[j, 2] + dx
                    and mean[i, 1] + mean[i, 3] <= mean[j, 1] + mean[j, 3] + dy
                    and (n2 > max(3, n1) or n1 < 3)):
                inside = True
                break
        if not inside:
            out[m] = mean[i]
            weights[m] = n1
            m += 1
    return out[:m], weights[:m]
