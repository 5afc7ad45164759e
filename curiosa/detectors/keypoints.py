"""Keypoint-matching detector learned from a group's fragments (thesis §3.5.2.1, spec §8).

The thesis matched SURF keypoints; SURF is patented and not in OpenCV's wheels, so SIFT is
the default, ORB the fast binary option and "lite" (:class:`LiteFeatures`: SIFT-like
keypoints on the frame's own pixel grid, SURF-like 64-d descriptors) the fast one that
detects about as much as SIFT. Each fragment of a group becomes a *template*: its
keypoints (centres inside the fragment's mask, descriptors from the unmasked crop so that
the object's edge against its surroundings is described, as the thesis asks) are
extracted once, at training time.

Detection in a frame:

1. keypoints and descriptors of the whole frame are computed once;
2. the frame is matched to the templates (L2 for SIFT, Hamming for ORB) with a ratio
   test: by default (``strategy="index"``) through one nearest-neighbour index over all
   templates, a frame descriptor being kept when its nearest template descriptor is
   clearly nearer than the nearest one of any *other object*; with
   ``strategy="templates"`` (the thesis's scheme) each template is brute-force matched
   and a match kept when the nearest frame descriptor is clearly nearer than the second;
3. with at least ``min_matches`` matches, a similarity (or homography) template -> frame
   is fitted with RANSAC; inliers whose keypoint orientation and size disagree with the
   transform are dropped (Lowe 2004's pose consistency: a true match predicts the pose
   on its own); the detection is accepted when at least ``min_inliers`` matches agree and the
   template's outline, projected through the homography, is a plausible object (convex,
   not folded, not degenerate, scale within ``scale_range`` of the template's size);
4. the projected outline (the fragment's contour) and its bounding box are the detection.

Frame descriptors are looked up strongest first ("lite": spread over the frame) in chunks,
so that a frame budget can stop the lookups; then templates are verified in parallel
threads (``concurrent.futures``; OpenCV releases the GIL inside ``knnMatch`` and
``findHomography``) until the per-frame time budget runs out (the thesis: "until the next
frame arrives"). Templates are tried in rounds: the first round takes the template with
most keypoints of every object, the second round the second best of every object, and so
on — "templates with most keypoints first" without letting one richly textured object use
the whole budget. Once an object is found, its remaining templates are skipped.
"""

from __future__ import annotations

import io
import json
import math
import threading
import time
import zipfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numba
import numpy as np

from ..errors import ParameterError

__all__ = [
    "Detection",
    "DetectionStats",
    "KeypointDetector",
    "LiteFeatures",
    "ObjectModel",
    "Template",
    "exclusive_detections",
    "points_in_polygon",
    "train_object",
]

METHODS = ("sift", "orb", "lite")
# SIFT contrast threshold: lower than Lowe's 0.04 because fragments are small and many
# household objects are weakly textured (measured on COIL-100: see bench/results).
SIFT_CONTRAST = 0.02
# Scales per octave: 2 instead of Lowe's 3 costs a third less and, on COIL views composited
# into clutter (tuned on learning views only), detected as many objects or more.
SIFT_LAYERS = 2
# Ratio-test defaults per method, tuned on COIL learning views only (templates from
# views 0°, 40°, ..., tests on 20°, 60°, ... on learning backgrounds; bench/results);
# "lite" takes SIFT's values (its 64-d descriptors are L2-normalised like SIFT's).
DEFAULT_RATIO = {"sift": 0.95, "orb": 0.8, "lite": 0.95}
#: Seed of OpenCV's RNG when FLANN's index is built (``KeypointDetector`` sets it in the
#: building thread, :meth:`KeypointDetector.detect`'s first call after templates change;
#: later OpenCV draws of that thread start from it too).
FLANN_SEED = 0
#: RANSAC inliers needed by default: ORB's binary descriptors collide more often, so
#: four chance inliers through clutter are common (1.3 % false positives in
#: ``bench objects``); six keep it under the thesis's 0.5 %.
DEFAULT_MIN_INLIERS = {"sift": 4, "orb": 6, "lite": 4}
LEGACY_RATIO = 0.85
#: Frame descriptors looked up in the template index per call; the frame budget is checked
#: between calls (256 lookups take about 5-10 ms on one core).
QUERY_CHUNK = 256
#: An IVF index's lists are trained again when the descriptors have grown (or shrunk) by
#: this factor since they were (``KeypointDetector._build_ivf``); in between, a rebuild
#: keeps them: their number, 2.5 sqrt(n), is then within a factor 1.4 of what it would be.
IVF_RETRAIN_GROWTH = 2.0


def _make_extractor(method: str, nfeatures: int, frame: bool = False):
    if method == "sift":
        return cv2.SIFT_create(
            nfeatures=nfeatures, nOctaveLayers=SIFT_LAYERS, contrastThreshold=SIFT_CONTRAST
        )
    if method == "orb":
        # small fast threshold and edge margin: fragments are small
        return cv2.ORB_create(
            nfeatures=nfeatures,
            scaleFactor=1.2,
            nlevels=6,
            edgeThreshold=15,
            patchSize=15,
            fastThreshold=10,
        )
    if method == "lite":
        # frames: keypoints ordered (and cut) round robin over the image, so that the
        # budget's first lookups cover it all (templates are the object only)
        return LiteFeatures(nfeatures, spread=frame)
    raise ParameterError(f"unknown keypoint method {method!r}; choose one of {METHODS}")


def _coarse_octave(packed: int) -> int:
    """SIFT's packed octave field moved one octave up, layer 0 (see :func:`_detect_compute`)."""
    o = packed & 255
    o = o - 256 if o >= 128 else o
    return (o + 1) & 255


def _detect_compute(ext, g: np.ndarray, mask, coarse: bool):
    """Keypoints and descriptors of one grey image.

    With ``coarse`` (SIFT only), every descriptor is sampled from the Gaussian image one
    octave coarser than the keypoint's (layer 0, same size and orientation, so the same
    image region): OpenCV's SIFT finds most keypoints in its 2x upsampled first octave and
    samples their descriptors there, on a grid four times denser than the image's own
    pixels. Sampling at half that density saves about a third of the frame's feature time
    (88 -> 56 ms CPU on 320 x 240 frames with ~800 keypoints) while the upsampled octave
    still *detects* the fine keypoints, which give most true matches; but the coarser
    descriptors match fewer of them (50 learned COIL objects, 200 held-out views, tuning
    seed 11: detection 62.5 -> 54 %, full search 136 -> 98 ms CPU), so it is an option,
    not the default. Templates and frames must be described the same way.
    """
    if not coarse:
        return ext.detectAndCompute(g, mask)
    kps = ext.detect(g, mask)
    if not kps:
        return kps, None
    for k in kps:
        k.octave = _coarse_octave(k.octave)
    return ext.compute(g, kps)


# -- "lite": SIFT-like keypoints and a SURF-like descriptor on the image's own pixel grid --
#
# OpenCV's SIFT doubles the image first and finds most of the keypoints that match small
# objects (60 % of the inliers) in that upsampled octave; building it, and describing each
# keypoint pixel by pixel there, costs most of a 320 x 240 frame's time. "lite" finds the
# same fine scales (sigma 0.8-1.6 px) by the same DoG extrema but on the frame's own grid,
# and describes every keypoint from a fixed grid of samples (SURF's sums of rotated
# gradients and of their absolute values, 4 x 4 cells x 4 = 64 values), so the cost per
# keypoint does not grow with its scale. The per-pixel and per-keypoint loops (extrema and
# their refinement, orientation histograms, descriptor cells) are numba kernels; the image
# work (Gaussian blurs, |DoG|, 3 x 3 maxima, bilinear sampling) is OpenCV's.

_LITE_SIGMA0 = 0.8  # scale of the finest layer (px); SIFT's upsampled octave starts there
_LITE_SAMPLES = 12  # descriptor samples per side (3 per cell); 16 cost more, found no more
_LITE_ORI = 9  # orientation samples per side of the disc


def _lite_tables():
    ns = _LITE_SAMPLES
    # descriptor grid in cell units (-2..2), with a one-sample border: gradients are the
    # differences of neighbouring samples (a derivative at the keypoint's scale)
    u = ((np.arange(-1, ns + 1) + 0.5) / (ns / 4) - 2).astype(np.float32)
    gu, gv = np.meshgrid(u, u)
    ones = np.ones(gu.size, np.float32)
    dbx = np.stack([ones, gu.ravel(), -gv.ravel()]).astype(np.float32)  # x = [x, hc, hs] @ dbx
    dby = np.stack([ones, gu.ravel(), gv.ravel()]).astype(np.float32)  # y = [y, hs, hc] @ dby
    a, b = np.meshgrid(u[1:-1], u[1:-1])
    gauss = np.exp(-(a**2 + b**2).ravel() / 8.0)  # sigma: half the window, as SIFT's
    w = np.clip(1 - np.abs((np.arange(ns) + 0.5) / (ns / 4) - 0.5 - np.arange(4)[:, None]), 0, 1)
    pool = np.einsum("ra,cb->abrc", w, w).reshape(ns * ns, 16) * gauss[:, None]  # bilinear cells
    # orientation: a disc of radius 4.5 sigma (SIFT's), Gaussian weight sigma = radius / 3
    o = np.linspace(-1, 1, _LITE_ORI, dtype=np.float32)
    oe = np.r_[2 * o[0] - o[1], o, 2 * o[-1] - o[-2]].astype(np.float32)
    ox, oy = np.meshgrid(oe, oe)
    ones = np.ones(ox.size, np.float32)
    obx, oby = np.stack([ones, ox.ravel()]), np.stack([ones, oy.ravel()])
    ix, iy = np.meshgrid(o, o)
    r2 = (ix**2 + iy**2).ravel()
    ow = np.where(r2 <= 1.0, np.exp(-4.5 * r2), 0.0)
    smooth = np.zeros((36, 36))
    for i in range(36):  # SIFT's [1 4 6 4 1] / 16 circular smoothing of the histogram
        for d, wt in ((-2, 1), (-1, 4), (0, 6), (1, 4), (2, 1)):
            smooth[(i + d) % 36, i] = wt / 16.0
    f32 = np.float32
    return (dbx, dby, pool.astype(f32), obx.astype(f32), oby.astype(f32), ow.astype(f32),
            smooth.astype(f32))


_LITE = _lite_tables()


def _axis_cells():
    """For each of the descriptor's sample rows (or columns): the two cell rows it feeds
    and their bilinear weights (the second weight zero when it feeds one)."""
    ns = _LITE_SAMPLES
    w = np.clip(1 - np.abs((np.arange(ns) + 0.5) / (ns / 4) - 0.5 - np.arange(4)[:, None]), 0, 1)
    cells, wts = np.zeros((ns, 2), np.int64), np.zeros((ns, 2), np.float32)
    for a in range(ns):
        (nz,) = np.nonzero(w[:, a] > 0)
        cells[a, : len(nz)], wts[a, : len(nz)] = nz, w[nz, a]
    return cells, wts


_LITE_AXIS_CELL, _LITE_AXIS_W = _axis_cells()
_LITE_AXIS_N = (_LITE_AXIS_W > 0).sum(axis=1).astype(np.int64)  # cells per sample row
_LITE_DGRID = ((np.arange(-1, _LITE_SAMPLES + 1) + 0.5) / (_LITE_SAMPLES / 4) - 2).astype(
    np.float32)  # descriptor sample grid (cell units), one-sample border
_LITE_OGRID = np.ascontiguousarray(_LITE[3][1, : _LITE_ORI + 2])  # orientation grid (radii)
_LITE_OW = np.ascontiguousarray(_LITE[5].reshape(_LITE_ORI, _LITE_ORI))
_LITE_GAUSS = np.exp(-(_LITE_DGRID[1:-1, None] ** 2 + _LITE_DGRID[None, 1:-1] ** 2) / 8.0).astype(
    np.float32)  # descriptor sample weights (sigma: half the window, as SIFT's)

# -- numba kernels of "lite" (compiled on first use and cached on disk) -----------------

# no NaN or infinity in images: the 3 x 3 x 3 maxima vectorise (the same values)
@numba.njit(cache=True, nogil=True, fastmath={"nnan", "ninf"})
def _lite_extrema(G, first, last, thr0, contrast, edge):
    """Refined DoG extrema of the Gaussian stack ``G`` (n, h, w) on layers first..last.

    A candidate is a pixel whose |DoG| (``|G[j + 1] - G[j]|``) exceeds ``thr0`` and is >=
    its 26 neighbours' (in scale and space; a maximum or minimum of the DoG but for rare
    sign changes next to it); one Newton step of Lowe's sub-pixel, sub-scale fit follows,
    then SIFT's contrast and edge tests. Returns (m, 5) float32 rows: x, y, scale offset
    (layers), |contrast|, layer; in row-major scan order, layer after layer.

    The 3 x 3 x 3 maxima are taken row by row from ``G``: each DoG layer's vertical
    maxima of |values| once per row (vectorised), then across layers and horizontally;
    writing and reading back whole |DoG| and dilated stacks (OpenCV's absdiff and dilate)
    cost twice as much, mostly in memory traffic.
    """
    _, h, w = G.shape
    out = np.empty((max(16, (h * w) // 8), 5), np.float32)
    flag = np.zeros(w, np.bool_)
    vmax = np.empty((last - first + 3, w), np.float32)  # DoG layers first-1..last+1
    tmax = np.empty(w, np.float32)
    m = 0
    e1 = (edge + 1.0) ** 2
    for y in range(4, h - 4):
        for t in range(last - first + 3):
            j = first - 1 + t
            a0 = G[j, y - 1]
            b0 = G[j + 1, y - 1]
            a1 = G[j, y]
            b1 = G[j + 1, y]
            a2 = G[j, y + 1]
            b2 = G[j + 1, y + 1]
            vt = vmax[t]
            for x in range(w):
                vt[x] = max(max(abs(b0[x] - a0[x]), abs(b1[x] - a1[x])), abs(b2[x] - a2[x]))
        for i in range(first, last + 1):
            # candidates of the row without branches (vectorised), then each one refined
            v0 = vmax[i - first]
            v1 = vmax[i - first + 1]
            v2 = vmax[i - first + 2]
            for x in range(w):
                tmax[x] = max(max(v0[x], v1[x]), v2[x])
            c0 = G[i, y]
            c1 = G[i + 1, y]
            for x in range(4, w - 4):
                v = abs(c1[x] - c0[x])
                flag[x] = (v > thr0) & (v >= max(max(tmax[x - 1], tmax[x]), tmax[x + 1]))
            for x in range(4, w - 4):
                if not flag[x]:
                    continue
                c = G[i + 1, y, x] - G[i, y, x]
                # DoG values: d0 at layer i, dm below, dp above
                d0c = np.float64(c)
                d0l = np.float64(G[i + 1, y, x - 1] - G[i, y, x - 1])
                d0r = np.float64(G[i + 1, y, x + 1] - G[i, y, x + 1])
                d0u = np.float64(G[i + 1, y - 1, x] - G[i, y - 1, x])
                d0d = np.float64(G[i + 1, y + 1, x] - G[i, y + 1, x])
                d0ul = np.float64(G[i + 1, y - 1, x - 1] - G[i, y - 1, x - 1])
                d0ur = np.float64(G[i + 1, y - 1, x + 1] - G[i, y - 1, x + 1])
                d0dl = np.float64(G[i + 1, y + 1, x - 1] - G[i, y + 1, x - 1])
                d0dr = np.float64(G[i + 1, y + 1, x + 1] - G[i, y + 1, x + 1])
                dmc = np.float64(G[i, y, x] - G[i - 1, y, x])
                dml = np.float64(G[i, y, x - 1] - G[i - 1, y, x - 1])
                dmr = np.float64(G[i, y, x + 1] - G[i - 1, y, x + 1])
                dmu = np.float64(G[i, y - 1, x] - G[i - 1, y - 1, x])
                dmd = np.float64(G[i, y + 1, x] - G[i - 1, y + 1, x])
                dpc = np.float64(G[i + 2, y, x] - G[i + 1, y, x])
                dpl = np.float64(G[i + 2, y, x - 1] - G[i + 1, y, x - 1])
                dpr = np.float64(G[i + 2, y, x + 1] - G[i + 1, y, x + 1])
                dpu = np.float64(G[i + 2, y - 1, x] - G[i + 1, y - 1, x])
                dpd = np.float64(G[i + 2, y + 1, x] - G[i + 1, y + 1, x])
                dx = (d0r - d0l) * 0.5
                dy = (d0d - d0u) * 0.5
                ds = (dpc - dmc) * 0.5
                dxx = d0r + d0l - 2 * d0c
                dyy = d0d + d0u - 2 * d0c
                dss = dpc + dmc - 2 * d0c
                dxy = (d0dr - d0dl - d0ur + d0ul) * 0.25
                dxs = (dpr - dpl - dmr + dml) * 0.25
                dys = (dpd - dpu - dmd + dmu) * 0.25
                c00 = dyy * dss - dys * dys
                c01 = dxs * dys - dxy * dss
                c02 = dxy * dys - dxs * dyy
                c11 = dxx * dss - dxs * dxs
                c12 = dxy * dxs - dxx * dys
                c22 = dxx * dyy - dxy * dxy
                det3 = dxx * c00 + dxy * c01 + dxs * c02
                if not abs(det3) > 1e-12:
                    continue
                inv = 1.0 / det3
                ox = -(c00 * dx + c01 * dy + c02 * ds) * inv
                oy = -(c01 * dx + c11 * dy + c12 * ds) * inv
                os_ = -(c02 * dx + c12 * dy + c22 * ds) * inv
                if not (abs(ox) < 1 and abs(oy) < 1 and abs(os_) < 1):
                    continue
                contr = d0c + 0.5 * (dx * ox + dy * oy + ds * os_)
                if not abs(contr) * 2 >= contrast:
                    continue
                tr = dxx + dyy
                det2 = dxx * dyy - dxy * dxy
                if not (det2 > 0 and tr * tr * edge < e1 * det2):
                    continue
                if m == out.shape[0]:
                    bigger = np.empty((2 * m, 5), np.float32)
                    bigger[:m] = out
                    out = bigger
                out[m, 0] = x + min(max(ox, -0.5), 0.5)
                out[m, 1] = y + min(max(oy, -0.5), 0.5)
                out[m, 2] = min(max(os_, -0.5), 0.5)
                out[m, 3] = abs(contr)
                out[m, 4] = i
                m += 1
    # found row by row, all layers: layer after layer (stable), rows in order within each
    cnt = np.zeros(last - first + 2, np.int64)
    for r in range(m):
        cnt[int(out[r, 4]) - first + 1] += 1
    for t in range(last - first + 1):
        cnt[t + 1] += cnt[t]
    res = np.empty((m, 5), np.float32)
    for r in range(m):
        t = int(out[r, 4]) - first
        res[cnt[t]] = out[r]
        cnt[t] += 1
    return res


@numba.njit(cache=True, nogil=True, fastmath=True)
def _grid_maps(x0, y0, ca, sa, grid):
    """``cv2.remap`` maps of a square grid per keypoint: (x0 + ca u - sa v,
    y0 + sa u + ca v) for u = grid[c], v = grid[r], row-major, one row per keypoint."""
    n = len(x0)
    ng = len(grid)
    mx = np.empty((n, ng * ng), np.float32)
    my = np.empty((n, ng * ng), np.float32)
    for k in range(n):
        for r in range(ng):
            v = grid[r]
            xr = x0[k] - sa[k] * v
            yr = y0[k] + ca[k] * v
            for c in range(ng):
                u = grid[c]
                mx[k, r * ng + c] = xr + ca[k] * u
                my[k, r * ng + c] = yr + sa[k] * u
    return mx, my


@numba.njit(cache=True, nogil=True, fastmath=True, inline="always")
def _atan2_bins(y, x):
    """atan2(y, x) in units of 10 degrees (the histogram's bins), in [0, 36], by OpenCV's
    fastAtan2 polynomial (within 0.3 degrees; what ``cv2.cartToPolar`` uses)."""
    ax = abs(x)
    ay = abs(y)
    if ax >= ay:
        c = ay / (ax + np.float32(1e-10))
        c2 = c * c
        a = (((np.float32(-0.04432655554792128) * c2 + np.float32(0.1555786518463281)) * c2
              + np.float32(-0.3258083974640975)) * c2 + np.float32(0.9997878412794807)) * c
    else:
        c = ax / (ay + np.float32(1e-10))
        c2 = c * c
        a = np.float32(0.5 * math.pi) - (
            ((np.float32(-0.04432655554792128) * c2 + np.float32(0.1555786518463281)) * c2
             + np.float32(-0.3258083974640975)) * c2 + np.float32(0.9997878412794807)) * c
    if x < 0:
        a = np.float32(math.pi) - a
    if y < 0:
        a = np.float32(2.0 * math.pi) - a
    return a * np.float32(36.0 / (2.0 * math.pi))


@numba.njit(cache=True, nogil=True, fastmath=True)
def _lite_orientation_hist(smp, weight):
    """36-bin gradient-orientation histograms (SIFT's, before smoothing) from each
    keypoint's (ng, ng) disc samples (one-sample border for the gradients).

    Per keypoint, the magnitudes and bins of all the disc's samples first (no branches:
    vectorised), then their votes: a third less time than voting sample by sample."""
    n, ng, _ = smp.shape
    hist = np.zeros((n, 36), np.float32)
    nd = 0
    for r in range(ng - 2):
        for c in range(ng - 2):
            nd += weight[r, c] != 0.0
    rs = np.empty(nd, np.int64)
    cs = np.empty(nd, np.int64)
    nd = 0
    for r in range(ng - 2):
        for c in range(ng - 2):
            if weight[r, c] != 0.0:
                rs[nd] = r
                cs[nd] = c
                nd += 1
    mag = np.empty(nd, np.float32)
    bins = np.empty(nd, np.float32)
    for k in range(n):
        s = smp[k]
        for t in range(nd):
            r = rs[t]
            c = cs[t]
            gx = s[r + 1, c + 2] - s[r + 1, c]
            gy = s[r + 2, c + 1] - s[r, c + 1]
            mag[t] = math.sqrt(gx * gx + gy * gy) * weight[r, c]
            bins[t] = _atan2_bins(gy, gx)
        hk = hist[k]
        for t in range(nd):
            bf = bins[t]
            b0 = min(int(bf), 35)  # bf in [0, 36]
            w1 = mag[t] * (bf - b0)
            hk[b0] += mag[t] - w1
            hk[b0 + 1 if b0 < 35 else 0] += w1
    return hist


@numba.njit(cache=True, nogil=True, fastmath=True)
def _lite_descriptors(smp, cell, cell_w, n_cell, gauss):
    """64-d SURF-like descriptors from each keypoint's (ng, ng) grid of samples (rotated
    with it): sums of the gradients along its axes (du, dv) and of their absolute values
    over 4 x 4 cells; ``cell``, ``cell_w``: the cells (and bilinear weights) each sample
    row or column feeds, ``n_cell``: how many (1 or 2); ``gauss``: the samples' weights.
    Not normalised.

    A sample feeds 1-4 cells (2.25 on average); the four sums of a cell are side by side,
    so that they are updated together. Skipping the zero-weight cells (+0 added: no
    change) and this layout cost a seventh less than updating four cells per sample.
    """
    n, ng, _ = smp.shape
    ni = ng - 2
    out = np.zeros((n, 64), np.float32)
    acc = np.zeros((16, 4), np.float32)
    for k in range(n):
        acc[:] = 0.0
        for r in range(ni):
            for c in range(ni):
                g = gauss[r, c]
                du = (smp[k, r + 1, c + 2] - smp[k, r + 1, c]) * g
                dv = (smp[k, r + 2, c + 1] - smp[k, r, c + 1]) * g
                adu = abs(du)
                adv = abs(dv)
                for a in range(n_cell[r]):
                    q0 = cell[r, a] * 4
                    wr = cell_w[r, a]
                    for b in range(n_cell[c]):
                        q = q0 + cell[c, b]
                        wt = wr * cell_w[c, b]
                        acc[q, 0] += wt * du
                        acc[q, 1] += wt * dv
                        acc[q, 2] += wt * adu
                        acc[q, 3] += wt * adv
        for j in range(4):
            for q in range(16):
                out[k, j * 16 + q] = acc[q, j]
    return out


@numba.njit(cache=True, nogil=True)
def _orientation_peaks(hs):
    """Dominant orientations of smoothed 36-bin histograms ``hs`` (n, 36), SIFT's: bins
    above both circular neighbours and >= 80 % of the row's highest, refined by a
    parabola through the three. Returns keypoint rows, bins and angles (radians, float32),
    row by row. The numpy version's dozen small array operations cost three times as
    much; the arithmetic (float32, the angle in float64) is the same, result for result.
    """
    n = hs.shape[0]
    pk = np.empty(n * 18, np.int64)
    pb = np.empty(n * 18, np.int64)
    th = np.empty(n * 18, np.float32)
    m = 0
    for k in range(n):
        row = hs[k]
        mx = row[0]
        for b in range(1, 36):
            mx = max(mx, row[b])
        thr = np.float32(0.8) * mx
        for b in range(36):
            lv = row[b - 1] if b > 0 else row[35]
            rv = row[b + 1] if b < 35 else row[0]
            cv = row[b]
            if cv > lv and cv > rv and cv >= thr:
                den = (lv - np.float32(2.0) * cv) + rv
                frac = np.float32(0.0)
                if abs(den) > np.float32(1e-12):
                    frac = (np.float32(0.5) * (lv - rv)) / den
                pk[m] = k
                pb[m] = b
                th[m] = np.float32((np.float64(b) + np.float64(frac)) * (2 * np.pi / 36))
                m += 1
    return pk[:m], pb[:m], th[:m]


@numba.njit(cache=True, nogil=True)
def _by_key(order, key, n_keys):
    """``order`` stably sorted by ``key[order]`` (integers 0..n_keys-1; counting sort)."""
    cnt = np.zeros(n_keys + 1, np.int64)
    for i in order:
        cnt[key[i] + 1] += 1
    for c in range(n_keys):
        cnt[c + 1] += cnt[c]
    out = np.empty_like(order)
    for i in order:
        out[cnt[key[i]]] = i
        cnt[key[i]] += 1
    return out


@numba.njit(cache=True, nogil=True)
def _spread_order(cell, key, n_cells):
    """Round robin over cells: the first (smallest ``key``) of every cell, in cell order
    among equal keys, then the second, ...; within a round by ``key``. The same
    permutation as numpy's ``o[lexsort((key[o], rank))]`` with ``o = lexsort((key,
    cell))`` and ``rank`` the position in its cell, for half the time (two stable sorts
    by ``key`` and two counting sorts instead of two lexsorts and the ranks' array
    operations)."""
    n = len(cell)
    by_key = np.argsort(key, kind="mergesort")  # stable
    order = _by_key(by_key, cell, n_cells)  # by cell, then key, then index
    rank = np.empty(n, np.int64)
    pos = np.zeros(n_cells, np.int64)
    for j in range(n):
        c = cell[order[j]]
        rank[j] = pos[c]
        pos[c] += 1
    ko = np.empty(n, key.dtype)
    for j in range(n):
        ko[j] = key[order[j]]
    # positions j of ``order`` by (rank, key, j)
    sel = _by_key(np.argsort(ko, kind="mergesort"), rank, max(n, 1))
    out = np.empty(n, np.int64)
    for j in range(n):
        out[j] = order[sel[j]]
    return out


def _remap_by_layer(layers, mx, my, bounds):
    """Bilinear samples at (mx, my), rows bounds[u]:bounds[u + 1] from ``layers[u]``;
    beyond a layer's edge its border pixels repeat."""
    out = np.empty_like(mx)
    for u in range(len(layers)):
        a, b = int(bounds[u]), int(bounds[u + 1])
        if b > a:
            out[a:b] = cv2.remap(layers[u], mx[a:b], my[a:b], cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REPLICATE)
    return out


def _blur(src: np.ndarray, sigma: float, dst: np.ndarray | None = None) -> np.ndarray:
    """Gaussian blur truncated at 3 sigma (OpenCV's float kernels reach 4 sigma: a third
    more taps for tails of 0.3 %, a change of DoG values below 1e-3)."""
    ks = 2 * math.ceil(3.0 * sigma) + 1
    return cv2.GaussianBlur(src, (ks, ks), sigma, dst=dst)


class LiteFeatures:
    """Fast SIFT-like keypoints with 64-d SURF-like descriptors (``method="lite"``).

    Keypoints are extrema of a difference-of-Gaussians stack as in SIFT (two layers per
    octave, sub-pixel and sub-scale refinement, contrast and edge tests, dominant
    orientations from a 36-bin gradient histogram, extra keypoints for peaks >= 80 %),
    but the first two octaves (sigma 0.8-3.2 px) are computed on the image's own pixel
    grid rather than on a 2x upsampled copy, and descriptors are sampled on a fixed
    12 x 12 grid scaled and turned with the keypoint, whatever its size.

    Parameters
    ----------
    nfeatures : int
        Largest number of keypoints kept (the highest-contrast ones).
    contrast, edge : float
        SIFT's contrast threshold (on [0, 1] intensities, per two layers) and edge ratio.
    spread : bool, default False
        Order (and cut to ``nfeatures``) the keypoints round robin over a 4 x 4 grid of
        the image, strongest first within each cell, rather than by contrast alone
        (frames: see :class:`KeypointDetector`).
    """

    def __init__(self, nfeatures: int = 1500, contrast: float = SIFT_CONTRAST, edge: float = 10.0,
                 spread: bool = False):
        self.nfeatures = int(nfeatures)
        self.spread = bool(spread)
        self.contrast = float(contrast)
        self.edge = float(edge)

    def _stacks(self, img: np.ndarray):
        """Gaussian stacks: (resolution, sigmas, images (n, h, w), layers searched).

        The first stack, at full resolution, spans two octaves (sigma 0.8 -> 6.4, seven
        images shared by both); each later one is one octave at half the resolution.
        """
        k = math.sqrt(2.0)  # two layers per octave (SIFT_LAYERS)
        res, sb, n_oct = 1.0, _LITE_SIGMA0, 2
        shape, prev = img.shape, None
        while min(shape) >= 16:
            n = 2 * n_oct + 3
            gs = np.empty((n, *shape), np.float32)
            # the first image written in place: blurred (camera: sigma 0.5), or decimated
            # from the previous stack
            if prev is None:
                _blur(img, math.sqrt(_LITE_SIGMA0**2 - 0.25), gs[0])
            else:
                gs[0] = prev[::2, ::2]
            sig = [sb]
            for i in range(1, n):
                sig.append(sb * k**i)
                _blur(gs[i - 1], math.sqrt(sig[-1] ** 2 - sig[-2] ** 2), gs[i])
            yield res, sig, gs, range(1, 2 * n_oct + 1)
            prev = gs[2 * n_oct]
            shape = prev[::2, ::2].shape
            sb, res, n_oct = sig[2 * n_oct] / 2, res / 2, 1

    def detect_and_compute(self, g: np.ndarray, mask: np.ndarray | None = None):
        """Keypoints and descriptors of a grey uint8 image.

        Returns
        -------
        kps : (n, 4) float32
            x, y, orientation (degrees, OpenCV's convention), size (2 sigma, px); highest
            contrast first (with ``spread``: round robin over the image's cells).
        desc : (n, 64) float32 or None
        """
        img = g.astype(np.float32) * np.float32(1.0 / 255.0)
        K, layers = self._extrema(img)
        if mask is not None and len(K):
            xi = np.clip(K[:, 0].round().astype(np.int64), 0, mask.shape[1] - 1)
            yi = np.clip(K[:, 1].round().astype(np.int64), 0, mask.shape[0] - 1)
            K = K[mask[yi, xi] > 0]
        if self.spread and len(K):
            # round robin over a 4 x 4 grid of the image, strongest first in every cell: an
            # object covering an eighth of the frame keeps its share of the keypoints kept
            # (and of those looked up within a frame budget) instead of losing them to a
            # high-contrast background
            h, w = g.shape
            cell = (np.minimum(K[:, 1] * 4 // h, 3) * 4 + np.minimum(K[:, 0] * 4 // w, 3))
            K = K[_spread_order(cell.astype(np.int64), -K[:, 3], 16)]
        else:
            K = K[np.argsort(-K[:, 3], kind="stable")]
        K = K[: self.nfeatures]
        if not len(K):
            return np.zeros((0, 4), np.float32), None
        return self._describe(K, layers)

    def _extrema(self, img: np.ndarray):
        """Refined DoG extrema of a [0, 1] float32 image (:func:`_lite_extrema`).

        Returns (n, 8) float32 rows (x, y, size in image pixels, |contrast|, index in
        ``layers``, sigma, x, y in the layer's pixels) and the Gaussian layers they lie in
        (those searched, of every stack; some may hold no keypoint).
        """
        thr0 = 0.25 * self.contrast  # SIFT's pre-test: 0.5 * contrast / layers
        found, layers, res_of, first_of, sigmas = [], [], [], [], []
        for res, sig, gs, ext in self._stacks(img):
            E = _lite_extrema(gs, ext.start, ext.stop - 1, thr0, self.contrast, self.edge)
            # the stack's layers ext.start.. are layers[len(layers)..]: E's layer index
            # (column 4) minus ext.start plus that offset indexes ``layers``
            first_of.append(len(layers) - ext.start)
            layers.extend(gs[u] for u in ext)
            sigmas.extend(sig[u] for u in ext)
            res_of.append(res)
            found.append(E)
        # all stacks at once: a dozen array operations per frame instead of per stack
        # (row by row the same arithmetic and dtypes as per stack)
        E = np.vstack(found) if found else np.zeros((0, 5), np.float32)
        counts = [len(e) for e in found]
        li = E[:, 4].astype(np.int64) + np.repeat(np.array(first_of, np.int64), counts)
        res = np.repeat(np.array(res_of, np.float64), counts)
        s = np.asarray(sigmas, np.float64)[li] * 2.0 ** (E[:, 2] / 2)
        K = np.empty((len(E), 8), np.float32)
        K[:, 0], K[:, 1] = E[:, 0] / res.astype(np.float32), E[:, 1] / res.astype(np.float32)
        K[:, 2], K[:, 3], K[:, 4], K[:, 5] = 2 * s / res, E[:, 3], li, s
        K[:, 6:] = E[:, :2]
        return K, layers

    def _describe(self, K: np.ndarray, layers: list[np.ndarray]):
        smooth = _LITE[6]
        # keypoints grouped by layer (one remap per layer), their order restored at the end
        lay = K[:, 4].astype(np.int64)
        perm = np.argsort(lay, kind="stable")
        Kp, lp = K[perm], lay[perm]
        nl = np.arange(len(layers) + 1)
        sig = Kp[:, 5].astype(np.float32)
        x0 = np.ascontiguousarray(Kp[:, 6], np.float32)
        y0 = np.ascontiguousarray(Kp[:, 7], np.float32)
        n, no = len(Kp), _LITE_ORI + 2
        mx, my = _grid_maps(x0, y0, (4.5 * sig).astype(np.float32), np.zeros(n, np.float32),
                            _LITE_OGRID)
        smp = _remap_by_layer(layers, mx, my, np.searchsorted(lp, nl))
        hist = _lite_orientation_hist(smp.reshape(n, no, no), _LITE_OW)
        pk, pb, theta = _orientation_peaks(hist @ smooth)  # image axes, y down
        hw = 3.0 * sig[pk]  # SIFT's cell width: 3 sigma
        hc = (hw * np.cos(theta)).astype(np.float32)
        hsn = (hw * np.sin(theta)).astype(np.float32)
        nd = _LITE_SAMPLES + 2
        mx, my = _grid_maps(x0[pk], y0[pk], hc, hsn, _LITE_DGRID)
        smp = _remap_by_layer(layers, mx, my, np.searchsorted(lp[pk], nl))
        desc = _lite_descriptors(smp.reshape(len(pk), nd, nd), _LITE_AXIS_CELL, _LITE_AXIS_W,
                                 _LITE_AXIS_N, _LITE_GAUSS)
        desc *= 512.0 / (np.linalg.norm(desc, axis=1, keepdims=True) + 1e-7)
        # back to the keypoints' order (then the orientations' bins)
        o = np.lexsort((pb, perm[pk]))
        kk = perm[pk[o]]
        kps = np.column_stack([K[kk, 0], K[kk, 1], np.degrees(theta[o]) % 360.0, K[kk, 2]])
        desc = desc[o]
        return kps.astype(np.float32), np.ascontiguousarray(desc, np.float32)


def _keypoints(ext, g: np.ndarray, mask, coarse: bool):
    """(n, 4) float32 x, y, orientation (degrees), size, and the descriptors of one grey
    image, whichever the extractor."""
    if isinstance(ext, LiteFeatures):
        return ext.detect_and_compute(g, mask)
    kps, desc = _detect_compute(ext, g, mask, coarse)
    pts = np.array([(*k.pt, k.angle, k.size) for k in kps], np.float32).reshape(-1, 4)
    if desc is not None and len(kps):
        # strongest first, as "lite" returns them: what a frame budget cuts is the weakest
        order = np.argsort([-k.response for k in kps], kind="stable")
        pts, desc = pts[order], desc[order]
    return pts, desc


_DESC_SHAPE = {"sift": (128, np.float32), "orb": (32, np.uint8), "lite": (64, np.float32)}


def _norm(method: str) -> int:
    return cv2.NORM_HAMMING if method == "orb" else cv2.NORM_L2


def _grey(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 2:
        g = image
    elif image.ndim == 3 and image.shape[2] == 3:
        g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    else:
        raise ParameterError(f"image must be (H, W) or (H, W, 3), got shape {image.shape}")
    if g.dtype != np.uint8:
        raise ParameterError(f"image must be uint8, got {g.dtype}")
    return np.ascontiguousarray(g)


@dataclass
class Template:
    """Keypoints of one fragment.

    Attributes
    ----------
    points : (n, 2) float32
        Keypoint positions in the template crop.
    descriptors : (n, d) float32 (SIFT) or uint8 (ORB)
    size : (w, h)
        Crop size.
    outline : (m, 2) float32
        The fragment's outer contour (simplified), in crop coordinates; the crop's
        rectangle when no mask was given.
    angles, scales : (n,) float32 or None
        Keypoint orientations (degrees) and sizes (crop pixels), used to check that
        matches agree with the fitted transform; None for models saved before they were
        kept (the check is then skipped).
    """

    points: np.ndarray
    descriptors: np.ndarray
    size: tuple[int, int]
    outline: np.ndarray
    angles: np.ndarray | None = None
    scales: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.points)


@dataclass
class ObjectModel:
    """All templates of one learned object (one group).

    Attributes
    ----------
    label : int
        The group id.
    method : {"sift", "orb", "lite"}
    templates : list of Template
        Sorted by number of keypoints, most first.
    coarse : bool
        SIFT descriptors sampled one octave coarser than the keypoints (see
        :func:`make_template`); False for ORB and for models saved before the option.
    """

    label: int
    method: str
    templates: list[Template] = field(default_factory=list)
    coarse: bool = False

    @property
    def n_keypoints(self) -> int:
        """Total keypoints over the templates."""
        return sum(len(t) for t in self.templates)

    def to_bytes(self) -> bytes:
        """Serialise (an ``.npz``, deflated; see :meth:`from_bytes`)."""
        arrays: dict[str, np.ndarray] = {}
        meta = {
            "label": int(self.label),
            "method": self.method,
            "n": len(self.templates),
            "format": "curiosa-keypoints-1",
            "coarse": bool(self.coarse),
        }
        for i, t in enumerate(self.templates):
            arrays[f"p{i}"] = t.points
            arrays[f"d{i}"] = t.descriptors
            arrays[f"s{i}"] = np.array(t.size, np.int32)
            arrays[f"o{i}"] = t.outline
            if t.angles is not None and t.scales is not None:
                arrays[f"a{i}"] = t.angles
                arrays[f"z{i}"] = t.scales
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
        # numpy's own .npz, deflated at level 1 rather than savez_compressed's 6: for 18
        # SIFT templates (2,383 keypoints) 20 against 114 ms, 424 against 365 KB; the
        # learning loop writes a model at every training
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED,
                             compresslevel=1) as zf:
            for name, a in arrays.items():
                with zf.open(f"{name}.npy", "w") as f:
                    np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> ObjectModel:
        """Inverse of :meth:`to_bytes`."""
        try:
            z = np.load(io.BytesIO(data), allow_pickle=False)
            meta = json.loads(bytes(z["meta"]).decode())
        except Exception as exc:  # noqa: BLE001 - any decoding failure
            raise ParameterError(f"not a serialised keypoint model ({exc})") from None
        if meta.get("format") != "curiosa-keypoints-1":
            raise ParameterError(f"unknown keypoint model format {meta.get('format')!r}")
        temps = [
            Template(
                z[f"p{i}"],
                z[f"d{i}"],
                tuple(int(v) for v in z[f"s{i}"]),
                z[f"o{i}"],
                z[f"a{i}"] if f"a{i}" in z.files else None,
                z[f"z{i}"] if f"z{i}" in z.files else None,
            )
            for i in range(meta["n"])
        ]
        return cls(int(meta["label"]), meta["method"], temps, bool(meta.get("coarse", False)))


def _outline(mask: np.ndarray | None, w: int, h: int) -> np.ndarray:
    if mask is not None and mask.any():
        cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        c = max(cs, key=cv2.contourArea)
        eps = 0.01 * cv2.arcLength(c, True)
        c = cv2.approxPolyDP(c, eps, True)
        if len(c) >= 3:
            return c.reshape(-1, 2).astype(np.float32)
    return np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float32)


def make_template(
    crop: np.ndarray,
    mask: np.ndarray | None = None,
    method: str = "sift",
    nfeatures: int = 300,
    upscale_below: int = 96,
    coarse: bool = False,
) -> Template:
    """Keypoints of one fragment crop.

    Parameters
    ----------
    crop : (h, w, 3) or (h, w) uint8
        The fragment's bounding box (unmasked, so the object's edge is described).
    mask : (h, w) bool, optional
        Object pixels; keypoints are kept only where the (slightly dilated) mask is set.
    method : {"sift", "orb", "lite"}
    nfeatures : int
        Largest number of keypoints kept.
    upscale_below : int
        Crops whose long side is shorter are enlarged (bilinear) to that size before
        extraction, since small fragments otherwise give few keypoints; points are mapped
        back to crop coordinates.
    coarse : bool, default False
        SIFT only: sample descriptors one octave coarser than the keypoints (about a
        third less frame feature time, fewer detections; see :func:`_detect_compute`).
        Frames must then be described the same way, which :class:`KeypointDetector`
        does when all its models are coarse. Ignored for ORB.
    """
    g = _grey(crop)
    h, w = g.shape
    m8 = None
    if mask is not None:
        mask = np.asarray(mask, bool)
        if mask.shape != (h, w):
            raise ParameterError(f"mask shape {mask.shape} does not match crop {(h, w)}")
        m8 = cv2.dilate(mask.astype(np.uint8) * 255, np.ones((3, 3), np.uint8))
    s = 1.0
    if max(h, w) < upscale_below:
        s = upscale_below / max(h, w)
        g = cv2.resize(g, (round(w * s), round(h * s)), interpolation=cv2.INTER_LINEAR)
        if m8 is not None:
            m8 = cv2.resize(m8, (g.shape[1], g.shape[0]), interpolation=cv2.INTER_NEAREST)
    ext = _make_extractor(method, nfeatures)
    kps, desc = _keypoints(ext, g, m8, coarse and method == "sift")
    if desc is None or not len(kps):
        pts = np.zeros((0, 2), np.float32)
        dim, dtype = _DESC_SHAPE[method]
        desc = np.zeros((0, dim), dtype)
        ang = sc = np.zeros(0, np.float32)
    else:
        pts = kps[:, :2] / s
        ang = np.ascontiguousarray(kps[:, 2])
        sc = kps[:, 3] / s
    return Template(pts, desc, (w, h), _outline(mask, w, h), ang, sc)


def train_object(
    label: int,
    crops: Sequence[np.ndarray],
    masks: Sequence | None = None,
    method: str = "sift",
    max_templates: int = 18,
    min_keypoints: int = 8,
    nfeatures: int = 300,
    coarse: bool = False,
) -> ObjectModel:
    """Train the keypoint model of one object from its group's fragments.

    Parameters
    ----------
    label : int
        The group id reported with detections.
    crops, masks : sequences
        Fragment crops (unmasked bounding boxes) and their bool masks (or None).
    method : {"sift", "orb", "lite"}
    max_templates : int, default 18
        At most this many fragments become templates, chosen evenly along the group's
        arrival order (which, for a moving camera or turntable, spreads them over
        viewpoints). 27 found more of the COIL composites' held-out views and fewer of
        the simulator's, with more false positives on both (session 26,
        ``bench/results/templates27/``).
    min_keypoints : int
        Fragments with fewer keypoints are not used.
    nfeatures : int
        Keypoints per template.
    coarse : bool, default False
        SIFT descriptors sampled one octave coarser (see :func:`make_template`).

    Returns
    -------
    ObjectModel
        Templates sorted by number of keypoints, most first; may be empty when no
        fragment has enough texture.
    """
    if method not in METHODS:
        raise ParameterError(f"unknown keypoint method {method!r}; choose one of {METHODS}")
    if masks is None:
        masks = [None] * len(crops)
    if len(masks) != len(crops):
        raise ParameterError(f"{len(masks)} masks for {len(crops)} crops")
    n = len(crops)
    idx = range(n) if n <= max_templates else np.linspace(0, n - 1, max_templates).round()
    temps = []
    for i in sorted({int(i) for i in idx}):
        t = make_template(crops[i], masks[i], method, nfeatures, coarse=coarse)
        if len(t) >= min_keypoints:
            temps.append(t)
    temps.sort(key=len, reverse=True)
    return ObjectModel(int(label), method, temps, coarse=bool(coarse and method == "sift"))


@dataclass
class Detection:
    """A learned object found in a frame.

    Attributes
    ----------
    label : int
        The object's (group's) id.
    inliers : int
        RANSAC inliers of the homography (the detection's score).
    matches : int
        Matches that passed the ratio test.
    homography : (3, 3) float64
        Template -> frame.
    outline : (m, 2) float32
        The template's outline projected into the frame.
    bbox : tuple of int
        ``(x, y, w, h)`` of the projected outline, clipped to the frame.
    template : int
        Index of the matching template in the object's model.
    points : (inliers, 2) float32
        Frame positions of the inlier keypoints.
    """

    label: int
    inliers: int
    matches: int
    homography: np.ndarray
    outline: np.ndarray
    bbox: tuple[int, int, int, int]
    template: int
    points: np.ndarray | None = None

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the bounding box."""
        x, y, w, h = self.bbox
        return (x + w / 2.0, y + h / 2.0)


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Which points lie inside a polygon (even-odd rule).

    Parameters
    ----------
    points : (n, 2) float array
        x, y of each point.
    polygon : (m, 2) float array
        Its corners in order (a detection's ``outline``).

    Returns
    -------
    (n,) bool array
    """
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), bool)
    for (x0, y0), (x1, y1) in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        crosses = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < xc)
    return inside


def exclusive_detections(dets: list[Detection], share: float) -> list[Detection]:
    """``dets`` (most inliers first) without those whose inlier keypoints lie, for at
    least ``share`` (0–1], inside the outline of a detection kept before them (the
    ``exclusive`` rule of :class:`KeypointDetector`)."""
    kept: list[Detection] = []
    for d in dets:
        pts = d.points
        if pts is not None and len(pts) and kept:
            covered = np.zeros(len(pts), bool)
            for k in kept:
                covered |= points_in_polygon(pts, k.outline)
            if covered.sum() >= share * len(pts):
                continue
        kept.append(d)
    return kept


@dataclass
class DetectionStats:
    """What one :meth:`KeypointDetector.detect` call did.

    Attributes
    ----------
    ms : float
        Wall time of the call.
    cpu_ms : float
        CPU time of the process during the call (all threads): the work done,
        whatever else the machine is running.
    ms_features : float
        Of which: the frame's keypoints.
    tried, skipped : int
        Templates matched / not reached within the budget (or skipped because their
        object was already found).
    frame_keypoints : int
    out_of_time : bool
        The budget ran out before everything was tried.
    queries_skipped : int
        Frame descriptors (the weakest) not looked up in the template index in time.
    """

    ms: float = 0.0
    cpu_ms: float = 0.0
    ms_features: float = 0.0
    tried: int = 0
    skipped: int = 0
    frame_keypoints: int = 0
    out_of_time: bool = False
    queries_skipped: int = 0


# fast-math without "no infs / no NaNs": the k best distances start at infinity
_SAFE_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@numba.njit(cache=True, nogil=True, inline="always")
def _keep_best(bd, bi, s, i):
    """Insert neighbour ``i`` at distance ``s`` into the sorted k-best lists ``bd``
    (distances) and ``bi`` (indices) if it is nearer than their last."""
    k = bd.shape[0]
    if s < bd[k - 1]:
        pos = k - 1
        while pos > 0 and bd[pos - 1] > s:
            bd[pos] = bd[pos - 1]
            bi[pos] = bi[pos - 1]
            pos -= 1
        bd[pos] = s
        bi[pos] = i


# compiled into each scan with the scan's own flags, as when it was part of _ivf_scan
@numba.njit(cache=True, nogil=True, fastmath=_SAFE_FASTMATH, inline="always")
def _probe_lists(cdist, c2, n_probe):
    """Which queries probe which list: each query (row of ``cdist``) probes the
    ``n_probe`` lists of smallest ``cdist[q, c] + c2[c]``; returns ``(cnt, qs)``, the
    queries probing list ``c`` being ``qs[cnt[c]:cnt[c + 1]]``, so that a scan can visit
    the lists in turn and read each from memory once per call."""
    nq, n_lists = cdist.shape
    n_probe = min(n_probe, n_lists)
    # the n_probe nearest centroids of every query (insertion into a short list)
    pl = np.empty((nq, n_probe), np.int64)
    pd = np.empty(n_probe, np.float32)
    for q in range(nq):
        n_p = 0
        for c in range(n_lists):
            v = cdist[q, c] + c2[c]
            if n_p < n_probe or v < pd[n_probe - 1]:
                pos = n_p if n_p < n_probe else n_probe - 1
                while pos > 0 and pd[pos - 1] > v:
                    pd[pos] = pd[pos - 1]
                    pl[q, pos] = pl[q, pos - 1]
                    pos -= 1
                pd[pos] = v
                pl[q, pos] = c
                if n_p < n_probe:
                    n_p += 1
    # the queries of every list
    cnt = np.zeros(n_lists + 1, np.int64)
    for q in range(nq):
        for p in range(n_probe):
            cnt[pl[q, p] + 1] += 1
    for c in range(n_lists):
        cnt[c + 1] += cnt[c]
    fill = cnt[:-1].copy()
    qs = np.empty(nq * n_probe, np.int64)
    for q in range(nq):
        for p in range(n_probe):
            c = pl[q, p]
            qs[fill[c]] = q
            fill[c] += 1
    return cnt, qs


@numba.njit(cache=True, nogil=True, fastmath=_SAFE_FASTMATH)
def _ivf_scan(Qq, Q, Xq, X, ids, offs, cdist, c2, n_probe, k, kq):
    """k nearest neighbours of each row of Q among the members of its ``n_probe`` lists
    of smallest ``cdist + c2`` (its squared distances to the lists' centroids, less
    its squared norm: ``-2 q.c`` and ``|c|^2``).

    Candidates are ranked on int8 codes (``Xq``, flat, each list's block (dc, members)
    row-major: a quarter of the memory traffic of float32; the queries' codes ``Qq`` the
    same integers as float32, and each list's converted once per call, rather than for
    every candidate), the ``kq``
    best by code distance are re-ranked on the float vectors. The lists are visited in
    turn, each with all the queries that probe it, so that every list is read from memory
    once per call. Returns (nq, k) int32 indices
    (-1: fewer found) and float32 squared L2 distances (inf), nearest first, as
    FLANN's ``knnSearch``.
    """
    nq, d = Q.shape
    dc = Qq.shape[1]
    n_lists = cdist.shape[1]
    # 1-2. the queries of every list (:func:`_probe_lists`)
    cnt, qs = _probe_lists(cdist, c2, n_probe)
    # 3. list by list: code distances, the kq best per query. The codes of a list are
    # stored dimension by dimension, so that the distances to all its members are
    # computed together (vectorised across members, no horizontal sums), then selected in
    # a second pass (the branches kept out of the arithmetic): 12 % faster than member by
    # member
    ci = np.zeros((nq, kq), np.int64)
    cd = np.zeros((nq, kq), np.float32)
    n_c = np.zeros(nq, np.int64)
    big = 1
    for c in range(n_lists):
        big = max(big, offs[c + 1] - offs[c])
    buf = np.empty(big, np.float32)
    fbuf = np.empty(big * dc, np.float32)
    for c in range(n_lists):
        a0, a1 = offs[c], offs[c + 1]
        nm = a1 - a0
        if cnt[c + 1] == cnt[c]:
            continue
        # the list's codes as float32 once, for all the queries that probe it (4 on
        # average), rather than converted again for every query
        xs = Xq[a0 * dc : a1 * dc]
        fl = fbuf[: dc * nm]
        for i in range(dc * nm):
            fl[i] = np.float32(xs[i])
        blk = fl.reshape(dc, nm)
        dist = buf[:nm]
        for t_ in range(cnt[c], cnt[c + 1]):
            q = qs[t_]
            qrow = Qq[q]
            # in float32 (exact: integers below 2^24, so that the order of the sums does
            # not matter), 8 or 16 to a vector; numba would widen integer arithmetic to
            # 64 bits. Four dimensions per pass: a quarter of the loads and stores of
            # ``dist`` and of the loops' overhead (lists are short)
            dist[:] = 0.0
            j = 0
            while j + 4 <= dc:
                q0, q1, q2, q3 = qrow[j], qrow[j + 1], qrow[j + 2], qrow[j + 3]
                x0, x1, x2, x3 = blk[j], blk[j + 1], blk[j + 2], blk[j + 3]
                for m in range(nm):
                    t0 = q0 - x0[m]
                    t1 = q1 - x1[m]
                    t2 = q2 - x2[m]
                    t3 = q3 - x3[m]
                    dist[m] += (t0 * t0 + t1 * t1) + (t2 * t2 + t3 * t3)
                j += 4
            for j_ in range(j, dc):
                qj = qrow[j_]
                xr = blk[j_]
                for m in range(nm):
                    t = qj - xr[m]
                    dist[m] += t * t
            nc = n_c[q]
            worst = cd[q, kq - 1] if nc == kq else np.float32(np.inf)
            for m in range(nm):
                sc = dist[m]
                if nc < kq or sc < worst:
                    pos = nc if nc < kq else kq - 1
                    while pos > 0 and cd[q, pos - 1] > sc:
                        cd[q, pos] = cd[q, pos - 1]
                        ci[q, pos] = ci[q, pos - 1]
                        pos -= 1
                    cd[q, pos] = sc
                    ci[q, pos] = a0 + m
                    if nc < kq:
                        nc += 1
                    if nc == kq:
                        worst = cd[q, kq - 1]
            n_c[q] = nc
    # 4. re-ranked on the float vectors
    I = np.full((nq, k), -1, np.int32)
    D = np.full((nq, k), np.inf, np.float32)
    for q in range(nq):
        bd = D[q]
        bi = I[q]
        for r in range(n_c[q]):
            m = ci[q, r]
            s = np.float32(0.0)
            for j in range(d):
                t = Q[q, j] - X[m, j]
                s += t * t
            _keep_best(bd, bi, s, ids[m])
    return I, D


def _ivf_training_rows(n: int, n_lists: int | None, seed: int):
    """An inverted file's list count (about ``2.5 sqrt(n)``), the rows its lists are
    trained on (all, or a seeded sample of 48 per list) and, among those, the first
    centres'."""
    C = min(int(n_lists) if n_lists else max(1, int(round(2.5 * math.sqrt(n)))), n)
    rng = np.random.default_rng(seed)
    pick = np.arange(n) if n <= 48 * C else np.sort(rng.choice(n, 48 * C, replace=False))
    return C, pick, np.sort(rng.choice(len(pick), C, replace=False))


class _IVFIndex:
    """Inverted-file nearest-neighbour index (float descriptors, L2).

    The descriptors are clustered by k-means (deterministic: seeded, on a subsample)
    into about ``2.5 sqrt(n)`` lists; a query is compared with the members of its
    ``probes`` nearest lists (:func:`_ivf_scan`) on int8 codes of its leading
    ``code_dims`` principal components (default: half the dimensions; None: all), and
    the ``k + extra`` nearest by code are re-ranked on the float descriptors. Against
    FLANN's randomised kd-trees ("lite", 50 objects, 43,000 descriptors, 4 trees and 16
    checks) it takes about two thirds of the time and finds far more of the true nearest
    neighbours, which the ratio test against the nearest *other object* needs: 85 % of
    an exact search's ratio-test matches instead of 44 %, and a quarter of the spurious
    ones.

    ``like``: take that index's lists, projection and code scale instead of training
    them (the k-means is what building costs), and ``assign``: each row's list when known
    (else the nearest centre's); :class:`KeypointDetector` rebuilds its index so while
    the descriptors are within a factor of :data:`IVF_RETRAIN_GROWTH` of those the lists
    were trained on (``n_trained_``).
    """

    def __init__(self, data: np.ndarray, probes: int = 4, n_lists: int | None = None,
                 iterations: int = 6, seed: int = 0, code_dims: int | None = -1,
                 extra: int = 2, like: _IVFIndex | None = None,
                 assign: np.ndarray | None = None):
        X = np.ascontiguousarray(data, np.float32)
        n = len(X)
        if like is not None:  # its lists, projection and code scale (see n_trained_)
            cen, C = like.centroids, len(like.centroids)
            self.n_trained_ = like.n_trained_
        else:
            C, pick, first = _ivf_training_rows(n, n_lists, seed)
            train = X[pick]
            cen = train[first].copy()
            for _ in range(iterations):
                a = self._nearest(train, cen)
                cnt = np.bincount(a, minlength=C)
                sums = np.zeros_like(cen)
                np.add.at(sums, a, train)
                nz = cnt > 0
                cen[nz] = sums[nz] / cnt[nz, None]
            self.n_trained_ = n
        a = self._nearest(X, cen) if assign is None else np.asarray(assign, np.int64)
        self.assign_ = a  # each row's list, in the order of ``data``
        order = np.argsort(a, kind="stable")
        self.centroids = cen
        self._c2 = np.ascontiguousarray((cen * cen).sum(axis=1), np.float32)
        self._neg2c = np.ascontiguousarray(-2.0 * cen.T, np.float32)
        self.offsets = np.r_[0, np.cumsum(np.bincount(a, minlength=C))].astype(np.int64)
        self.ids = order.astype(np.int32)
        self.data = np.ascontiguousarray(X[order])
        if like is not None:
            self.mean, self.rot, self.scale = like.mean, like.rot, like.scale
        else:
            if code_dims == -1:
                code_dims = max(1, X.shape[1] // 2)
            if code_dims is not None and code_dims < X.shape[1]:
                # codes of the leading principal components (distances then approximate)
                self.mean = X.mean(axis=0)
                _, _, vt = np.linalg.svd(X[:: max(1, n // 20000)] - self.mean,
                                         full_matrices=False)
                self.rot = np.ascontiguousarray(vt[:code_dims].T, np.float32)
            else:
                self.mean, self.rot = None, None
            Y = self._project(X)
            self.scale = np.float32(127.0 / max(float(np.abs(Y).max()), 1e-12))
        codes = self._quantise(self._project(self.data))
        # each list's codes dimension by dimension (see :func:`_ivf_scan`)
        bounds = zip(self.offsets[:-1].tolist(), self.offsets[1:].tolist(), strict=True)
        self.codes = np.concatenate([codes[a:b].T.ravel() for a, b in bounds])
        self.probes = max(1, min(int(probes), C))
        self.extra = int(extra)  # candidates re-ranked beyond k

    @staticmethod
    def _nearest(X, cen, chunk: int = 8192):
        """Index of each row's nearest centroid (in chunks: bounded memory)."""
        c2, out = (cen * cen).sum(axis=1), np.empty(len(X), np.int64)
        for a in range(0, len(X), chunk):
            out[a : a + chunk] = (c2[None] - 2.0 * (X[a : a + chunk] @ cen.T)).argmin(axis=1)
        return out

    def nearest_lists(self, X: np.ndarray) -> np.ndarray:
        """The list of each row of ``X`` (its nearest centre)."""
        return self._nearest(np.ascontiguousarray(X, np.float32), self.centroids)

    def _project(self, X):
        return X if self.rot is None else (X - self.mean) @ self.rot

    def _quantise(self, X):
        return np.clip(np.rint(X * self.scale), -127, 127).astype(np.int8)

    def knnSearch(self, q, k, params=None):  # noqa: N802 - FLANN's name
        q = np.ascontiguousarray(q, np.float32)
        d = q @ self._neg2c  # -2 q.c (the scan adds |c|^2)
        qq = self._quantise(self._project(q)).astype(np.float32)
        return _ivf_scan(qq, q, self.codes, self.data, self.ids, self.offsets, d, self._c2,
                         self.probes, int(k), int(k) + self.extra)


@numba.njit(cache=True, nogil=True, inline="always")
def _popcount64(x):
    """Set bits of a uint64 (the SWAR count: LLVM vectorises it over the words; measured
    as fast here as the popcnt instruction through an intrinsic)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return (x * np.uint64(0x0101010101010101)) >> np.uint64(56)


@numba.njit(cache=True, nogil=True, inline="always")
def _hamming(a, b):
    s = np.uint64(0)
    for w in range(a.shape[0]):
        s += _popcount64(a[w] ^ b[w])
    return s


@numba.njit(cache=True, nogil=True)
def _hamming_nearest(X, C):
    """Index of each row of X's nearest row of C (uint64 words, Hamming)."""
    out = np.empty(X.shape[0], np.int64)
    for i in range(X.shape[0]):
        best, bj = np.uint64(1 << 62), 0
        for j in range(C.shape[0]):
            s = _hamming(X[i], C[j])
            if s < best:
                best, bj = s, j
        out[i] = bj
    return out


@numba.njit(cache=True, nogil=True)
def _bit_votes(bits, a, n_lists):
    """Per list: members (n_lists,) and how many of them set each bit (n_lists, n_bits)."""
    n, nb = bits.shape
    votes = np.zeros((n_lists, nb), np.int32)
    size = np.zeros(n_lists, np.int32)
    for i in range(n):
        c = a[i]
        size[c] += 1
        for b in range(nb):
            votes[c, b] += bits[i, b]
    return votes, size


@numba.njit(cache=True, nogil=True)
def _bivf_scan(Q, X, ids, offs, cen, n_probe, k):
    """k nearest neighbours (Hamming) of each row of Q among the members of its
    ``n_probe`` nearest lists; descriptors as uint64 words. The lists are visited in
    turn, each with all the queries that probe it (every list read from memory once per
    call). Returns (nq, k) int32 indices (-1: fewer found) and float32 distances (inf),
    nearest first, as FLANN's ``knnSearch``."""
    nq = Q.shape[0]
    n_lists = cen.shape[0]
    cdist = np.empty((nq, n_lists), np.float32)
    for q in range(nq):
        for c in range(n_lists):
            cdist[q, c] = np.float32(_hamming(Q[q], cen[c]))
    cnt, qs = _probe_lists(cdist, np.zeros(n_lists, np.float32), n_probe)
    I = np.full((nq, k), -1, np.int32)
    D = np.full((nq, k), np.inf, np.float32)
    for c in range(n_lists):
        for t_ in range(cnt[c], cnt[c + 1]):
            q = qs[t_]
            qrow = Q[q]
            bd = D[q]
            bi = I[q]
            for m in range(offs[c], offs[c + 1]):
                s = np.float32(_hamming(qrow, X[m]))
                _keep_best(bd, bi, s, ids[m])
    return I, D


class _BinaryIVFIndex:
    """Inverted-file nearest-neighbour index for binary descriptors (ORB, Hamming).

    The descriptors are clustered by k-majority (k-means in Hamming space: a list's
    centre has each bit its members mostly have; deterministic, seeded, on a subsample)
    into about ``2.5 sqrt(n)`` lists; a query's distances to the members of its
    ``probes`` nearest lists are exact Hamming distances (:func:`_bivf_scan`, popcounts
    on 64-bit words). FLANN's LSH tables suit random bits, but ORB's descriptors of
    similar textures share long prefixes, so its buckets fill up: on the simulator's
    640 x 480 frames (20 objects, 115,000 template descriptors) LSH took 80 ms per frame
    for its lookups; this index takes about a sixth of that and its ratio-test
    detections equal those of an exact search. Building it takes about 0.7 s for those
    115,000 descriptors (LSH 0.5 s) and grows as ``n^1.5``.
    """

    def __init__(self, data: np.ndarray, probes: int = 4, n_lists: int | None = None,
                 iterations: int = 6, seed: int = 0, like: _BinaryIVFIndex | None = None,
                 assign: np.ndarray | None = None):
        data = np.ascontiguousarray(data, np.uint8)
        if data.ndim != 2 or data.shape[1] % 8:
            raise ParameterError(f"binary descriptors must be (n, 8k) uint8, got {data.shape}")
        X = data.view(np.uint64)
        n = len(X)
        if like is not None:  # its lists (as _IVFIndex's ``like``)
            cen, C = like.centroids, len(like.centroids)
            self.n_trained_ = like.n_trained_
        else:
            C, pick, first = _ivf_training_rows(n, n_lists, seed)
            train, train_bits = X[pick], np.unpackbits(data[pick], axis=1)
            cen = train[first].copy()
            for _ in range(iterations):
                votes, size = _bit_votes(train_bits, _hamming_nearest(train, cen), C)
                nz = size > 0  # an emptied list keeps its centre
                cen[nz] = np.packbits(2 * votes[nz] > size[nz, None], axis=1).view(np.uint64)
            self.n_trained_ = n
        a = _hamming_nearest(X, cen) if assign is None else np.asarray(assign, np.int64)
        self.assign_ = a  # each row's list, in the order of ``data``
        order = np.argsort(a, kind="stable")
        self.centroids = np.ascontiguousarray(cen)
        self.offsets = np.r_[0, np.cumsum(np.bincount(a, minlength=C))].astype(np.int64)
        self.ids = order.astype(np.int32)
        self.data = np.ascontiguousarray(X[order])
        self.probes = max(1, min(int(probes), C))

    def nearest_lists(self, X: np.ndarray) -> np.ndarray:
        """The list of each row of ``X`` ((n, 8k) uint8; its nearest centre)."""
        return _hamming_nearest(np.ascontiguousarray(X, np.uint8).view(np.uint64),
                                self.centroids)

    def knnSearch(self, q, k, params=None):  # noqa: N802 - FLANN's name
        q = np.ascontiguousarray(q, np.uint8).view(np.uint64)
        return _bivf_scan(q, self.data, self.ids, self.offsets, self.centroids,
                          self.probes, int(k))


def _template_attrs(t: Template) -> np.ndarray:
    """(n, 2) orientation and size of a template's keypoints (NaN when not stored)."""
    if t.angles is None or t.scales is None or len(t.angles) != len(t.points):
        return np.full((len(t.points), 2), np.nan, np.float32)
    return np.stack([t.angles, t.scales], axis=1).astype(np.float32)


def _pose_consistent(
    H: np.ndarray,
    src_attr: np.ndarray,
    dst_attr: np.ndarray,
    max_angle: float = 30.0,
    max_scale: float = 1.6,
) -> np.ndarray:
    """Matches whose keypoint orientation and size changes agree with the transform.

    A keypoint's orientation turns with the object and its size scales with it (Lowe
    2004, §7.3), so a true match predicts the pose on its own: a chance match among
    clutter that happens to land within the RANSAC threshold rarely also has the right
    orientation and size. Matches without stored attributes (NaN) pass.
    """
    a = H[:2, :2] / H[2, 2]
    rot = math.degrees(math.atan2(a[1, 0], a[0, 0]))
    scale = math.sqrt(max(abs(float(np.linalg.det(a))), 1e-12))
    d_ang = (dst_attr[:, 0] - src_attr[:, 0] - rot + 180.0) % 360.0 - 180.0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = dst_attr[:, 1] / (src_attr[:, 1] * scale)
    ok = (np.abs(d_ang) <= max_angle) & (r <= max_scale) & (r >= 1.0 / max_scale)
    return ok | np.isnan(src_attr).any(axis=1)


# Pose-clustering cells (Lowe 2004, §7.3): 30° of rotation by one octave of scale, on
# four grids shifted by half a cell so that a pose near a cell border is not split.
_ROT_BIN = 30.0
_N_ROT = 12


@numba.njit(cache=True, nogil=True)
def _best_pose_cells(keys, tid, n_templates, per_template):
    """Mask of the matches in their template's most voted cell: ``keys`` (grids, n) are
    cell keys (``template * per_template + cell``) of every match on each grid; a grid's
    best cell of a template is its most voted one (the smallest key on ties), and a
    later grid replaces an earlier one's only with strictly more votes."""
    n_grids, n = keys.shape
    best_count = np.zeros(n_templates, np.int64)
    best_grid = np.full(n_templates, -1, np.int64)
    best_cell = np.full(n_templates, -1, np.int64)
    g_count = np.zeros(n_templates, np.int64)
    g_cell = np.zeros(n_templates, np.int64)
    for g in range(n_grids):
        ks = np.sort(keys[g])
        i = 0
        while i < n:
            j = i
            while j < n and ks[j] == ks[i]:
                j += 1
            t = ks[i] // per_template
            if j - i > g_count[t]:
                g_count[t] = j - i
                g_cell[t] = ks[i]
            i = j
        for i in range(n):
            t = ks[i] // per_template
            if g_count[t] > 0:
                if g_count[t] > best_count[t]:
                    best_count[t] = g_count[t]
                    best_grid[t] = g
                    best_cell[t] = g_cell[t]
                g_count[t] = 0
    keep = np.zeros(n, np.bool_)
    for i in range(n):
        t = tid[i]
        gb = best_grid[t]
        keep[i] = gb >= 0 and keys[gb, i] == best_cell[t]
    return keep


@numba.njit(cache=True, nogil=True)
def _pose_keys(rot, lsc, tid):
    """Cell keys (4 grids, n) of the matches' rotations (degrees, [0, 360)) and log2
    scales (float32; NaN or infinite: unknown, put in cell 0), and which are known.
    The numpy version's twenty small array operations cost eight times as much (0.18
    ms for 325 matches); the arithmetic (float32, floor, clip to +-7.9) is the same,
    value for value."""
    n = len(rot)
    keys = np.empty((4, n), np.int64)
    known = np.empty(n, np.bool_)
    lo, hi = np.float32(-7.9), np.float32(7.9)
    for i in range(n):
        r, ls = rot[i], lsc[i]
        kn = np.isfinite(r) and np.isfinite(ls)
        known[i] = kn
        if not kn:
            r, ls = np.float32(0.0), np.float32(0.0)
        ls = min(max(ls, lo), hi)
        g = 0
        for dr in (np.float32(0.0), np.float32(0.5)):
            rb = np.int64(np.floor(r / np.float32(_ROT_BIN) + dr)) % _N_ROT
            for ds in (np.float32(0.0), np.float32(0.5)):
                sb = np.int64(np.floor(ls + np.float32(8.0) + ds))  # 0..16
                keys[g, i] = (tid[i] * _N_ROT + rb) * 17 + sb
                g += 1
    return keys, known


def _pose_cluster(
    tid: np.ndarray, src_attr: np.ndarray, dst_attr: np.ndarray, n_templates: int
) -> np.ndarray:
    """Boolean mask of the matches in each template's most voted pose cell.

    Every match predicts the template's rotation (change of keypoint orientation) and
    scale (ratio of keypoint sizes). Matches of a true detection agree; clutter matches
    scatter. Keeping, per template, only the matches of its most populated (rotation,
    log2 scale) cell lets RANSAC skip most clutter candidates outright and raises the
    inlier share of the others. Matches without stored attributes (NaN) are kept.
    """
    n = len(tid)
    if n == 0:
        return np.zeros(0, bool)
    rot = (dst_attr[:, 0] - src_attr[:, 0]) % 360.0
    with np.errstate(divide="ignore", invalid="ignore"):
        lsc = np.log2(dst_attr[:, 1] / src_attr[:, 1])
    # per template: the most voted cell over the four grids (first grid wins ties; within
    # a grid, the smallest cell key), see :func:`_best_pose_cells`
    tid = np.asarray(tid, np.int64)
    keys, known = _pose_keys(np.asarray(rot, np.float32), np.asarray(lsc, np.float32), tid)
    keep = _best_pose_cells(keys, tid, int(n_templates), _N_ROT * 17)
    return keep | ~known


def _sane_homography(
    H: np.ndarray, outline: np.ndarray, max_anisotropy: float = 3.0, max_perspective: float = 2.0
) -> bool:
    """Reject homographies no rigid object view produces: mirrored, strongly stretched
    in one direction, or with strong perspective over the template."""
    if abs(H[2, 2]) < 1e-12:
        return False
    Hn = H / H[2, 2]
    a = Hn[:2, :2]
    if np.linalg.det(a) <= 0:
        return False
    sv = np.linalg.svd(a, compute_uv=False)
    if sv[1] <= 1e-9 or sv[0] / sv[1] > max_anisotropy:
        return False
    w = outline @ Hn[2, :2] + 1.0
    return bool(w.min() > 0 and w.max() / w.min() <= max_perspective)


def _plausible(
    outline: np.ndarray, tsize: tuple[int, int], frame_shape, scale_range: tuple[float, float]
) -> bool:
    hull = cv2.convexHull(outline.reshape(-1, 1, 2))
    area = float(cv2.contourArea(outline.reshape(-1, 1, 2)))
    hull_area = float(cv2.contourArea(hull))
    if hull_area <= 1.0 or area < 0.8 * hull_area:  # folded or strongly non-convex
        return False
    t_area = float(tsize[0] * tsize[1])
    s = math.sqrt(hull_area / max(t_area, 1.0))
    if not scale_range[0] <= s <= scale_range[1]:
        return False
    h, w = frame_shape[:2]
    x0, y0 = outline.min(axis=0)
    x1, y1 = outline.max(axis=0)
    # mostly inside the frame
    ix = max(0.0, min(x1, w) - max(x0, 0)) * max(0.0, min(y1, h) - max(y0, 0))
    return ix >= 0.5 * (x1 - x0) * (y1 - y0)


@numba.njit(cache=True, nogil=True)
def _ratio_matches(idx, dist, idx_obj, idx_tmpl, idx_known, allowed, ratio, strict, sqrt_dist):
    """Ratio-test matches of an index search: (rows, cols, templates) of the kept
    neighbours, one per (frame descriptor, template) (its nearest), by row then template.

    ``idx``, ``dist``: (n, k) neighbours (-1: none) and distances (squared L2 when
    ``sqrt_dist``), nearest first. A neighbour is kept when it is nearer than ``ratio``
    times the nearest neighbour of another object (``strict`` when none of the k is of
    another object, the k-th distance then standing in, or when its template has no
    keypoint attributes), and its index entry is ``allowed``.
    """
    nq, k = idx.shape
    rows = np.empty(nq * k, np.int64)
    cols = np.empty(nq * k, np.int64)
    tids = np.empty(nq * k, np.int64)
    d = np.empty(k, np.float64)
    o = np.empty(k, np.int64)
    pj = np.empty(k, np.int64)
    pt = np.empty(k, np.int64)
    m = 0
    for q in range(nq):
        kth = -np.inf
        for j in range(k):
            i = idx[q, j]
            if i >= 0:
                v = np.float64(dist[q, j])
                d[j] = math.sqrt(max(v, 0.0)) if sqrt_dist else v
                o[j] = idx_obj[i]
                if d[j] < np.inf and d[j] > kth:
                    kth = d[j]
            else:
                d[j] = np.inf
                o[j] = -1
        n_p = 0
        for j in range(k):
            i = idx[q, j]
            if i < 0 or not allowed[i]:
                continue
            other = np.inf
            for l_ in range(k):
                if o[l_] != o[j] and d[l_] < other:
                    other = d[l_]
            no_other = other == np.inf
            if no_other:
                other = kth
            r = ratio if (idx_known[i] and not no_other) else strict
            if not d[j] < r * other:
                continue
            t = idx_tmpl[i]
            dup = False
            for a in range(n_p):
                if pt[a] == t:
                    dup = True
                    break
            if dup:
                continue
            # insertion by template
            pos = n_p
            while pos > 0 and pt[pos - 1] > t:
                pt[pos] = pt[pos - 1]
                pj[pos] = pj[pos - 1]
                pos -= 1
            pt[pos] = t
            pj[pos] = j
            n_p += 1
        for a in range(n_p):
            rows[m] = q
            cols[m] = pj[a]
            tids[m] = pt[a]
            m += 1
    return rows[:m], cols[:m], tids[:m]


class KeypointDetector:
    """Detects learned objects in frames by keypoint matching (thesis §3.5.2.1).

    Parameters
    ----------
    method : {"sift", "orb", "lite"}, default "sift"
        ``"lite"``: SIFT-like keypoints found on the frame's own pixel grid and 64-d
        SURF-like descriptors (:class:`LiteFeatures`): about half SIFT's CPU time per
        frame for as many detections of 50 learned objects (bench/results/objects.md).
    ratio : float, optional
        Lowe's ratio test (against the nearest *other object* in the index strategy,
        which is why it can be looser than the usual 0.75-0.8; the pose check below
        removes what a loose ratio lets through). Default 0.95 for SIFT, 0.8 for ORB
        (binary descriptors of small patches collide more often).
    min_matches : int, optional
        Ratio-test matches needed before fitting a transform; default ``min_inliers``.
    min_inliers : int, optional
        RANSAC inliers (pose-consistent ones when ``pose_check``) needed to accept a
        detection; default 4 for SIFT, 6 for ORB. Small COIL-like objects at 80-120 px
        often give only 5-10 true matches, so the old 8 matches / 6 inliers of a
        homography missed most of them.
    min_inlier_ratio : float, default 0.2
        ... and at least this share of the template's pose-clustered matches, and half
        of it of all its ratio-test matches, must be inliers: chance transforms through
        clutter gather a handful of inliers among many matches.
    ransac_threshold : float, default 8.0
        Reprojection error (pixels) of an inlier (a similarity only approximates a
        turntable's out-of-plane rotation).
    scale_range : (float, float), default (0.25, 4.0)
        Accepted sqrt(area) ratio of the projected outline to the template.
    frame_features : int, default 1500
        Keypoints extracted from each frame.
    threads : int, default 2
        Matching threads (1 = no thread pool).
    budget_ms : float or None, default 33
        Per-frame time budget of :meth:`detect`, frame keypoints included; index lookups
        (in chunks of ``QUERY_CHUNK`` frame descriptors, strongest first) and templates
        not started by then are skipped. None = try every template.
    strategy : {"index", "templates"}, default "index"
        ``"index"``: one approximate nearest-neighbour index (see ``index``: inverted
        files by default, or FLANN's kd-trees) over the descriptors of every
        template; each frame descriptor is matched
        once, the ratio test compares its nearest neighbour with the nearest one of a
        *different object* (Lowe 2004: neighbouring views of one object share points);
        matches vote for templates, which are verified (RANSAC) in order of votes.
        ``"templates"``: the thesis's scheme — each template brute-force matched to the
        frame (ratio test on the two nearest frame descriptors), in rounds of "most
        keypoints first". The index costs O(log) per descriptor and suits many objects.
    k, checks : int
        Neighbours retrieved and FLANN leaf checks (FLANN index only) of the index
        strategy.
    index : {"auto", "flann", "ivf"}, default "auto"
        Nearest-neighbour index of the index strategy: FLANN (randomised kd-trees, or LSH
        for ORB) or an inverted file (float descriptors: k-means lists, int8 codes
        re-ranked on the floats, :class:`_IVFIndex`, which finds many more of the true
        nearest neighbours than kd-trees at the same cost; ORB: k-majority lists, exact
        Hamming distances within them, :class:`_BinaryIVFIndex`, about a sixth of LSH's
        lookup time for the same detections). "auto": the inverted file. SIFT took FLANN
        until session 25; on the COIL composites (``curiosa bench objects``, seeds 0 / 1)
        the inverted file finds 50.0 / 67.8 % of the held-out views at 0.18 / 0.11 %
        false positives against FLANN's 47.2 / 68.3 % at 0.23 / 0.13 %, in less time, and
        a learning loop can keep its lists from one training to the next
        (:data:`IVF_RETRAIN_GROWTH`), where FLANN's trees are built afresh.
    probes : int, default 4
        Lists of the inverted file searched per frame descriptor.
    frame_scale : float, default 1
        Frames are resized by this factor before their keypoints are computed (points are
        mapped back). SIFT doubles the image internally first, so 0.5 costs about a
        quarter and mostly drops the finest, interpolated scale.
    geometry : {"similarity", "homography"}, default "similarity"
        Transform template -> frame fitted by RANSAC: a similarity (shift, rotation,
        scale; two matches per hypothesis) or a homography (four per hypothesis).
    pose_check : bool, default True
        Count as inliers only matches whose keypoint orientation and size changes agree
        with the fitted transform (within 30° and a factor 1.6); this is what keeps
        false positives low with few inliers.
    guarantee_first : bool, default True
        The first (most promising) template of every object is verified even after the
        budget is spent, so that a slow machine still finds objects; later ones are
        skipped. False makes the budget strict.
    exclusive : float or None, default 0.5
        What is seen belongs to one object: a detection whose inlier keypoints lie, for
        at least this share, inside the outline of a detection with more inliers is
        dropped (two groups of one object found at once, the weaker one's template
        projecting its outline off the object; on the simulator's tuning seeds at
        640 x 480 it removes a third of SIFT's false positives, 34 -> 22 and 12 -> 9, and
        no detection; any share from 0.3 to 0.8 gives the same). None keeps every
        detection.

    Examples
    --------
    >>> det = KeypointDetector("orb")                               # doctest: +SKIP
    >>> det.add(train_object(3, crops, masks, method="orb"))        # doctest: +SKIP
    >>> [d.label for d in det.detect(frame)]                        # doctest: +SKIP
    [3]
    """

    def __init__(
        self,
        method: str = "sift",
        ratio: float | None = None,
        min_matches: int | None = None,
        min_inliers: int | None = None,
        ransac_threshold: float = 8.0,
        scale_range: tuple[float, float] = (0.25, 4.0),
        frame_features: int = 1500,
        threads: int = 2,
        budget_ms: float | None = 33.0,
        strategy: str = "index",
        k: int = 6,
        checks: int = 32,
        guarantee_first: bool = True,
        min_inlier_ratio: float = 0.2,
        frame_scale: float = 1.0,
        geometry: str = "similarity",
        pose_check: bool = True,
        index: str = "auto",
        probes: int = 4,
        exclusive: float | None = 0.5,
    ) -> None:
        if method not in METHODS:
            raise ParameterError(f"unknown keypoint method {method!r}; choose one of {METHODS}")
        if ratio is None:
            ratio = DEFAULT_RATIO[method]
        if min_inliers is None:
            min_inliers = DEFAULT_MIN_INLIERS[method]
        if min_matches is None:
            min_matches = min_inliers
        if not 0.0 < ratio < 1.0:
            raise ParameterError(f"ratio must be in (0, 1), got {ratio!r}")
        if min_inliers < 4 or min_matches < min_inliers:
            raise ParameterError("need min_matches >= min_inliers >= 4")
        if strategy not in ("index", "templates"):
            raise ParameterError(f"strategy must be 'index' or 'templates', got {strategy!r}")
        if geometry not in ("homography", "similarity"):
            raise ParameterError(
                f"geometry must be 'homography' or 'similarity', got {geometry!r}"
            )
        if threads < 1:
            raise ParameterError(f"threads must be >= 1, got {threads!r}")
        if index not in ("auto", "flann", "ivf"):
            raise ParameterError(f"index must be 'auto', 'flann' or 'ivf', got {index!r}")
        if probes < 1:
            raise ParameterError(f"probes must be >= 1, got {probes!r}")
        if budget_ms is not None and budget_ms <= 0:
            raise ParameterError(f"budget_ms must be > 0 or None, got {budget_ms!r}")
        if exclusive is not None and not 0.0 < exclusive <= 1.0:
            raise ParameterError(f"exclusive must be in (0, 1] or None, got {exclusive!r}")
        self.exclusive = exclusive
        self.method = method
        self.ratio = float(ratio)
        self.min_matches = int(min_matches)
        self.min_inliers = int(min_inliers)
        self.ransac_threshold = float(ransac_threshold)
        self.scale_range = (float(scale_range[0]), float(scale_range[1]))
        self.frame_features = int(frame_features)
        self.threads = int(threads)
        self.budget_ms = budget_ms
        self.strategy = strategy
        self.guarantee_first = bool(guarantee_first)
        self.min_inlier_ratio = float(min_inlier_ratio)
        self.geometry = geometry
        self.pose_check = bool(pose_check)
        if not 0.1 <= frame_scale <= 4.0:
            raise ParameterError(f"frame_scale must be in [0.1, 4], got {frame_scale!r}")
        self.frame_scale = float(frame_scale)
        self.k = int(k)
        self.checks = int(checks)
        self.index = index
        self.probes = int(probes)
        self.models: dict[int, ObjectModel] = {}
        self._index = None
        # the IVF index last built and each template's lists in it (see _build_ivf)
        self._ivf_last: _IVFIndex | _BinaryIVFIndex | None = None
        self._ivf_lists: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._extractor = _make_extractor(method, self.frame_features, frame=True)
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None
        self._order: list[tuple[int, int]] | None = None
        self.last_stats = DetectionStats()

    # -- models ---------------------------------------------------------------------
    def add(self, model: ObjectModel) -> None:
        """Add (or replace) the model of one object."""
        if model.method != self.method:
            raise ParameterError(
                f"model of object {model.label} uses {model.method}, detector uses {self.method}"
            )
        self.models[int(model.label)] = model
        self._order = None
        self._index = None

    def remove(self, label: int) -> None:
        """Forget one object."""
        self.models.pop(int(label), None)
        self._order = None
        self._index = None

    def fit_object(self, label: int, crops, masks=None, **kw) -> ObjectModel:
        """Train and add the model of one object (see :func:`train_object`)."""
        model = train_object(label, crops, masks, method=self.method, **kw)
        self.add(model)
        return model

    def __len__(self) -> int:
        return len(self.models)

    def _schedule(self) -> list[tuple[int, int]]:
        # rounds: rank r of every object, objects with more keypoints first within a round
        if self._order is None:
            order = []
            for label, m in self.models.items():
                for r, t in enumerate(m.templates):
                    order.append((r, -len(t), label))
            order.sort()
            self._order = [(label, r) for r, _, label in order]
        return self._order

    # -- detection ------------------------------------------------------------------
    def frame_features_of(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Keypoint positions (n, 2) and descriptors of a frame."""
        pts, desc, _ = self._frame_features(image)
        return pts, desc

    def _frame_features(self, image: np.ndarray):
        """Positions (n, 2), descriptors, and (n, 2) orientation (degrees) and size."""
        g = _grey(image)
        if self.frame_scale != 1.0:
            interp = cv2.INTER_AREA if self.frame_scale < 1 else cv2.INTER_LINEAR
            g = cv2.resize(g, None, fx=self.frame_scale, fy=self.frame_scale, interpolation=interp)
        # frames are described as the models are; models of both kinds (e.g. some loaded
        # from an older memory) get the original sampling, which the old ones need
        coarse = bool(self.models) and all(m.coarse for m in self.models.values())
        with self._lock:  # feature extractors are not guaranteed thread-safe
            kps, desc = _keypoints(self._extractor, g, None, coarse)
        pts = kps[:, :2] / self.frame_scale
        attrs = np.column_stack([kps[:, 2], kps[:, 3] / self.frame_scale])
        return pts, desc, attrs

    # -- geometric verification -------------------------------------------------------
    def _verify(
        self, label: int, rank: int, src: np.ndarray, dst: np.ndarray, shape, votes, deadline
    ) -> tuple[str, Detection | None]:
        """RANSAC and plausibility of one template's matches (``votes``: how many matches
        the template had before pose clustering, the base of ``min_inlier_ratio``)."""
        if deadline is not None and time.perf_counter() > deadline:
            return "late", None
        t = self.models[label].templates[rank]
        if len(src) < self.min_matches:
            return "tried", None
        src_attr, dst_attr = src[:, 2:], dst[:, 2:]
        src, dst = np.ascontiguousarray(src[:, :2]), np.ascontiguousarray(dst[:, :2])
        if self.geometry == "similarity":
            # 4 degrees of freedom (shift, scale, rotation): two matches make a hypothesis,
            # so weakly textured objects with a handful of true matches can be verified,
            # and chance agreements among clutter matches are rarer than for a homography
            A, inl = cv2.estimateAffinePartial2D(
                src, dst, method=cv2.RANSAC, ransacReprojThreshold=self.ransac_threshold,
                maxIters=500, confidence=0.995, refineIters=10,
            )
            H = None if A is None else np.vstack([A, [0.0, 0.0, 1.0]])
        else:
            H, inl = cv2.findHomography(
                src, dst, cv2.RANSAC, self.ransac_threshold, maxIters=500, confidence=0.995
            )
        if H is None or inl is None:
            return "tried", None
        inl = inl.ravel().astype(bool)
        if self.pose_check:
            inl &= _pose_consistent(H, src_attr, dst_attr)
        n_in = int(inl.sum())
        # half the share over all the template's votes: clutter inflates them when few
        # objects compete in the ratio test
        need = max(self.min_inliers, self.min_inlier_ratio * len(src),
                   0.5 * self.min_inlier_ratio * votes)
        if n_in < need:
            return "tried", None
        if not _sane_homography(H, t.outline):
            return "tried", None
        outline = cv2.perspectiveTransform(t.outline.reshape(-1, 1, 2), H).reshape(-1, 2)
        if not np.isfinite(outline).all() or not _plausible(
            outline, t.size, shape, self.scale_range
        ):
            return "tried", None
        h, w = shape[:2]
        x0, y0 = np.clip(outline.min(axis=0), 0, [w - 1, h - 1])
        x1, y1 = np.clip(outline.max(axis=0), 0, [w - 1, h - 1])
        bbox = (int(x0), int(y0), int(math.ceil(x1 - x0)) + 1, int(math.ceil(y1 - y0)) + 1)
        return "tried", Detection(label, n_in, len(src), H, outline.astype(np.float32), bbox,
                                  rank, dst[inl].astype(np.float32))

    # -- strategy "templates": every template matched by brute force (the thesis) ---------
    def _match_template(self, label: int, rank: int, fpts, fdesc, shape, deadline):
        if deadline is not None and time.perf_counter() > deadline:
            return "late", None
        t = self.models[label].templates[rank]
        if len(t) < self.min_matches:
            return "tried", None
        knn = cv2.BFMatcher(_norm(self.method)).knnMatch(t.descriptors, fdesc, k=2)
        src, dst, used = [], [], set()
        for pair in knn:
            if len(pair) < 2:
                continue
            a, b = pair
            if a.distance < self.ratio * b.distance and a.trainIdx not in used:
                used.add(a.trainIdx)
                src.append(a.queryIdx)
                dst.append(a.trainIdx)
        tp = np.hstack([t.points, _template_attrs(t)])
        return self._verify(
            label,
            rank,
            tp[np.asarray(src, np.int64)].reshape(-1, 4),
            fpts[np.asarray(dst, np.int64)].reshape(-1, 4),
            shape,
            len(src),
            deadline,
        )

    # -- strategy "index": one nearest-neighbour index over all templates ------------------
    def _index_kind(self) -> str:
        if self.index == "auto":  # SIFT too since session 25 (docs/objects.md)
            return "ivf"
        return self.index

    def _build_index(self) -> None:
        descs, obj, tmpl, pts = [], [], [], []
        self._tlist: list[tuple[int, int]] = []
        for label, m in self.models.items():
            for r, t in enumerate(m.templates):
                if len(t) == 0:
                    continue
                ti = len(self._tlist)
                self._tlist.append((label, r))
                descs.append(t.descriptors)
                obj.append(np.full(len(t), label, np.int64))
                tmpl.append(np.full(len(t), ti, np.int64))
                pts.append(np.hstack([t.points, _template_attrs(t)]))
        if not descs:
            self._index = False
            return
        data = np.ascontiguousarray(np.vstack(descs))
        if self._index_kind() == "ivf":
            # the inverted file keeps its own (sorted) copy, and the templates theirs: the
            # stacked input is let go (a third copy of every descriptor)
            self._idx_data = None
            self._build_ivf(descs, data)
        else:
            self._idx_data = data  # flann keeps a pointer
            if self.method != "orb":
                params = {"algorithm": 1, "trees": 4}  # randomised kd-trees
            else:
                params = {
                    "algorithm": 6,
                    "table_number": 6,
                    "key_size": 24,
                    "multi_probe_level": 0,
                }  # LSH for binary descriptors
            # the randomised kd-trees (and LSH tables) draw from this thread's OpenCV
            # RNG: a fixed seed gives the same templates the same index, so that a
            # detector rebuilt from them finds what it found before (unseeded, SIFT's
            # detection on the simulator bench varied by about 2 points between runs)
            cv2.setRNGSeed(FLANN_SEED)
            self._index = cv2.flann_Index(self._idx_data, params)
        self._idx_obj = np.concatenate(obj)
        self._idx_tmpl = np.concatenate(tmpl)
        self._idx_pts = np.concatenate(pts).astype(np.float32)
        self._idx_known = np.isfinite(self._idx_pts[:, 2:]).all(axis=1)

    def _build_ivf(self, descs: list[np.ndarray], data: np.ndarray) -> None:
        """The IVF index of the templates' descriptors (``descs``, in ``_tlist`` order,
        stacked in ``data``).

        Training its lists (k-means) is what building costs, and the learning loop adds
        or replaces an object every few frames: with 209 objects ("lite", the composites'
        frames 1,700-1,800 in ``curiosa bench loop``), 32 builds of 0.9 s each took 29 of
        those 100 frames' 34 s. So the lists of the last training are kept while the descriptors
        stay within a factor of :data:`IVF_RETRAIN_GROWTH` of those they were trained on,
        and each template's rows keep their lists from one build to the next: only a new
        template's rows are assigned.
        """
        ivf = _BinaryIVFIndex if self.method == "orb" else _IVFIndex
        n, prev = len(data), self._ivf_last
        if prev is not None and prev.n_trained_ / IVF_RETRAIN_GROWTH <= n <= (
                IVF_RETRAIN_GROWTH * prev.n_trained_):
            parts: list[np.ndarray | None] = []
            for key, d in zip(self._tlist, descs, strict=True):
                hit = self._ivf_lists.get(key)
                parts.append(hit[1] if hit is not None and hit[0] is d else None)
            new = [d for d, a in zip(descs, parts, strict=True) if a is None]
            if new:
                fresh = iter(np.split(prev.nearest_lists(np.vstack(new)),
                                      np.cumsum([len(d) for d in new])[:-1]))
                parts = [next(fresh) if a is None else a for a in parts]
            self._index = ivf(data, probes=self.probes, like=prev,
                              assign=np.concatenate(parts))
        else:
            self._index = ivf(data, probes=self.probes)
        ends = np.cumsum([len(d) for d in descs])
        self._ivf_lists = {key: (d, self._index.assign_[e - len(d) : e])
                           for key, d, e in zip(self._tlist, descs, ends.tolist(), strict=True)}
        self._ivf_last = self._index

    def _index_candidates(self, fpts, fdesc, labels, deadline=None, stats=None,
                          exclude=None):
        """Ratio-test matches grouped by template: list of (n, label, rank, src, dst, votes)
        (``votes`` counts the template's matches before pose clustering). The templates of
        the objects in ``exclude`` are taken out of the neighbours (the search looks that
        many neighbours further) as if they had never been learned.

        Frame descriptors (strongest keypoints first) are looked up in chunks of
        ``QUERY_CHUNK``; past ``deadline`` the remaining ones are left out, so that the
        frame budget holds (the first chunk always runs). Without a deadline the IVF
        index takes them all in one call (the same neighbours): every list is then read
        once per frame, not once per chunk (15 % less lookup time for ~560 descriptors).
        """
        if self._index is None:
            self._build_index()
        if self._index is False:
            return []
        k = self.k
        if exclude is not None:
            exclude = np.fromiter(exclude, np.int64)
            k += sum(len(self.models[int(e)].templates) for e in exclude
                     if int(e) in self.models)
        k = int(min(k, len(self._idx_obj)))
        if k < 2:
            return []
        q = np.ascontiguousarray(fdesc)
        parts = []
        chunk = QUERY_CHUNK
        if deadline is None and self._index_kind() == "ivf":
            chunk = max(1, len(q))
        for a in range(0, len(q), chunk):
            # with guarantee_first, the first chunk runs even late (a slow machine still
            # finds the most salient objects); strictly, nothing starts after the deadline
            late = deadline is not None and time.perf_counter() > deadline
            if late and (parts or not self.guarantee_first):
                if stats is not None:
                    stats.out_of_time = True
                    stats.queries_skipped = len(q) - a
                break
            parts.append(self._index.knnSearch(q[a : a + chunk], k,
                                               params={"checks": self.checks}))
        if not parts:
            return []
        idx = np.vstack([p[0] for p in parts])
        dist = np.vstack([p[1] for p in parts])
        if exclude is not None and len(exclude):
            gone = (idx >= 0) & np.isin(self._idx_obj[np.where(idx >= 0, idx, 0)], exclude)
            idx = np.where(gone, -1, idx)
        fpts = fpts[: len(idx)]
        # Lowe (2004): compare with the nearest neighbour from a *different object*, since
        # neighbouring views of the same object hold the same physical point. When all k
        # neighbours are of one object, the k-th distance is a lower bound. The loose
        # ratio needs a real competitor: with no other object among the k neighbours (few
        # objects learned, or one object's many views) the k-th distance is only a
        # same-object bound, and so are templates saved without keypoint attributes (no
        # pose clustering): both keep the stricter ratio used before. One match per
        # (frame keypoint, template): the nearest. See :func:`_ratio_matches`.
        allowed = (np.ones(len(self._idx_obj), np.bool_) if labels is None else
                   np.isin(self._idx_obj, np.fromiter(labels, np.int64)))
        rows, cols, tid = _ratio_matches(
            np.ascontiguousarray(idx, np.int32), np.ascontiguousarray(dist, np.float32),
            self._idx_obj, self._idx_tmpl, self._idx_known, allowed, self.ratio,
            min(self.ratio, LEGACY_RATIO), self.method != "orb")
        if not len(rows):
            return []
        idx = np.where(idx >= 0, idx, 0)
        votes = np.bincount(tid, minlength=len(self._tlist))
        if self.pose_check:
            keep = _pose_cluster(
                tid, self._idx_pts[idx[rows, cols], 2:], fpts[rows, 2:], len(self._tlist)
            )
            rows, cols, tid = rows[keep], cols[keep], tid[keep]
        # only templates with enough matches become candidates: slicing out the others
        # (hundreds per frame with many objects) cost more than the matching itself
        counts = np.bincount(tid, minlength=len(self._tlist))
        enough = counts[tid] >= self.min_matches
        rows, cols, tid = rows[enough], cols[enough], tid[enough]
        if not len(tid):
            return []
        order = np.argsort(tid, kind="stable")
        rows, cols, tid = rows[order], cols[order], tid[order]
        src_all = self._idx_pts[idx[rows, cols]]
        dst_all = fpts[rows]
        starts = np.r_[0, np.flatnonzero(np.diff(tid)) + 1, len(tid)]
        out = []
        for a, b in zip(starts[:-1].tolist(), starts[1:].tolist(), strict=True):
            t_ = int(tid[a])
            label, rank = self._tlist[t_]
            out.append((b - a, label, rank, src_all[a:b], dst_all[a:b], int(votes[t_])))
        out.sort(key=lambda c: -c[0])
        return out

    # -- detection ------------------------------------------------------------------
    def detect(
        self,
        image: np.ndarray,
        budget_ms: float | None | str = "default",
        labels: Sequence[int] | None = None,
        exclude: Sequence[int] | None = None,
    ) -> list[Detection]:
        """Find the learned objects in one frame.

        Parameters
        ----------
        image : (H, W, 3) RGB or (H, W) grey uint8
        budget_ms : float, None or "default"
            Time budget for this call (``"default"``: the detector's ``budget_ms``);
            None tries every candidate template.
        labels : sequence of int, optional
            Look only for these objects.
        exclude : sequence of int, optional
            Search as if these objects had never been learned: their templates neither
            match nor compete in the ratio test (``labels`` only stops them being
            reported). For a learned fragment, which its own object's templates would
            otherwise claim: which *other* object does it look like?

        Returns
        -------
        list of Detection
            At most one per object (its template with most inliers), most inliers first.
            ``self.last_stats`` tells how many templates were tried in time.
        """
        t0 = time.perf_counter()
        c0 = time.process_time()
        budget = self.budget_ms if budget_ms == "default" else budget_ms
        deadline = None if budget is None else t0 + budget / 1000.0
        stats = DetectionStats()
        shape = np.shape(image)
        fpts, fdesc, fattr = self._frame_features(image)
        stats.ms_features = (time.perf_counter() - t0) * 1000.0
        stats.frame_keypoints = len(fpts)
        found: dict[int, Detection] = {}
        fpts = np.hstack([fpts, fattr])  # x, y, angle, size: what verification needs
        if fdesc is not None and len(fpts) >= self.min_matches and self.models:
            if self.strategy == "index":
                cands = self._index_candidates(fpts, fdesc, labels, deadline, stats,
                                               exclude)
                jobs = [
                    (self._verify, (lab, r, s, d, shape, v), lab) for _, lab, r, s, d, v in cands
                ]
            else:
                order = self._schedule()
                if labels is not None:
                    keep = {int(v) for v in labels}
                    order = [o for o in order if o[0] in keep]
                if exclude is not None:
                    gone = {int(v) for v in exclude}
                    order = [o for o in order if o[0] not in gone]
                jobs = [
                    (self._match_template, (lab, r, fpts, fdesc, shape), lab) for lab, r in order
                ]
            # the first job of every object always runs (a slow machine still sees each
            # object's best template); later ones only while the budget lasts
            seen: set[int] = set()
            for i, (fn, args, lab) in enumerate(jobs):
                first = self.guarantee_first and lab not in seen
                seen.add(lab)
                jobs[i] = (fn, (*args, None if first else deadline), lab)
            self._run(jobs, found, stats)
        out = sorted(found.values(), key=lambda d: -d.inliers)
        if self.exclusive is not None:
            out = exclusive_detections(out, self.exclusive)
        stats.ms = (time.perf_counter() - t0) * 1000.0
        stats.cpu_ms = (time.process_time() - c0) * 1000.0
        self.last_stats = stats
        return out

    def _run(self, jobs, found: dict[int, Detection], stats: DetectionStats) -> None:
        """Run verification jobs in order, ``threads`` at a time, until the deadline; an
        object found skips its later jobs."""
        step = self.threads
        pool = self._get_pool() if self.threads > 1 else None
        for i in range(0, len(jobs), step):
            batch = [j for j in jobs[i : i + step] if j[2] not in found]
            stats.skipped += min(step, len(jobs) - i) - len(batch)
            if pool is None:
                results = [fn(*args) for fn, args, _ in batch]
            else:
                futs = [pool.submit(fn, *args) for fn, args, _ in batch]
                results = [f.result() for f in futs]
            for (_, _, lab), (status, det) in zip(batch, results, strict=True):
                if status == "late":
                    stats.out_of_time = True
                    stats.skipped += 1
                    continue
                stats.tried += 1
                if det is not None and (lab not in found or det.inliers > found[lab].inliers):
                    found[lab] = det
            if stats.out_of_time:
                stats.skipped += max(0, len(jobs) - i - step)
                return

    def _get_pool(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="curiosa-kp")
        return self._pool

    def close(self) -> None:
        """Stop the matching threads (also done when the detector is garbage collected)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    def __repr__(self) -> str:
        return (
            f"KeypointDetector({self.method!r}, {len(self.models)} object(s), "
            f"{sum(len(m.templates) for m in self.models.values())} template(s))"
        )


def draw_detections(
    image: np.ndarray, detections: Sequence[Detection], color=(0, 255, 0)
) -> np.ndarray:
    """Copy of ``image`` with each detection's projected outline and label drawn."""
    out = np.ascontiguousarray(image.copy())
    for d in detections:
        pts = d.outline.reshape(-1, 1, 2).round().astype(np.int32)
        cv2.polylines(out, [pts], True, color, 2, cv2.LINE_AA)
        x, y, _, _ = d.bbox
        cv2.putText(
            out,
            f"#{d.label}",
            (x + 2, max(y - 3, 10)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            color,
            1,
            cv2.LINE_AA,
        )
    return out
