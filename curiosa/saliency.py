"""The saliency map of thesis §3.3.2 (spec §2): global colour contrast, a local
centre–surround histogram contrast computed with integral histograms, and their fusion.

The public function is :func:`saliency_map`; :func:`global_saliency` and
:func:`center_surround` return the two parts (Eq. 3 and Eq. 5) on their own scales.
The ``default`` configuration adds two steps after Eq. 6 (issue 3), both off in
``thesis``: the map is multiplied by :func:`boundary_connectivity` (the minimum barrier
distance from the image border in siRGB, raised to ``barrier``) and contrast-enhanced by
a sigmoid around its Otsu threshold (``enhance``), which flattens the background.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from ._validate import as_rgb_image, check_p
from .color import sirgb_and_saturation
from .config import PerceptionConfig, resolve_config
from .errors import ParameterError

_SQRT2 = math.sqrt(2.0)
_M_FLOOR = 1.0
_D_FLOOR = 0.02


@numba.njit(cache=True, nogil=True, inline="always")
def _sigmoid(c):
    return 1.0 / (1.0 + math.exp(-c))


@numba.njit(cache=True, nogil=True)
def _reference_colour(theta, phi, lum, band):
    """Mean (theta, phi, l) over the whole image (band = 0) or over the frame of
    ``band`` pixels along its border."""
    h, w = lum.shape
    st = 0.0
    sp = 0.0
    sl = 0.0
    n = 0
    for y in range(h):
        inner_row = band <= y < h - band
        for x in range(w):
            if band > 0 and inner_row and band <= x < w - band:
                continue
            st += theta[y, x]
            sp += phi[y, x]
            sl += lum[y, x]
            n += 1
    return st / n, sp / n, sl / n


@numba.njit(cache=True, nogil=True)
def _global_kernel(theta, phi, lum, sat, band, out):
    # float32 throughout (the reference colour is summed in float64): it halves the cost,
    # and M moves by one float32 rounding step.
    h, w = lum.shape
    rt, rp, rl = _reference_colour(theta, phi, lum, band)
    mt, mp, ml = np.float32(rt), np.float32(rp), np.float32(rl)
    # The saturation of an 8-bit RGB pixel takes the 256 values k / 255: its sigmoid is
    # looked up (the same float32 value the colour conversion computes), not evaluated.
    weight = np.empty(256, np.float32)
    for k in range(256):
        weight[k] = _sigmoid(10.0 * (np.float32(k) * np.float32(1.0 / 255.0) - 0.5))
    n = h * w
    th, ph, lu = theta.reshape(n), phi.reshape(n), lum.reshape(n)
    sa, o = sat.reshape(n), out.reshape(n)
    one = np.float32(1.0)
    for i in range(n):
        dt = mt - th[i]
        dp = mp - ph[i]
        m_chroma = math.sqrt(dt * dt + dp * dp)
        m_int = abs(ml - lu[i])
        s = weight[min(int(sa[i] * np.float32(255.0) + np.float32(0.5)), 255)]
        o[i] = s * m_chroma + (one - s) * m_int


@numba.njit(cache=True, nogil=True)
def _block_histograms(theta, phi, lum, sat, bins, s):
    """Per s x s block: histograms of l, phi, theta, summed saturation, pixel count."""
    h, w = lum.shape
    nby = (h + s - 1) // s
    nbx = (w + s - 1) // s
    nb3 = 3 * bins
    hist = np.zeros((nby, nbx, 3, bins), np.int32)
    flat = hist.reshape(nby * nbx * nb3)
    ssat = np.zeros((nby, nbx), np.float64)
    cnt = np.zeros((nby, nbx), np.int32)
    scale = np.float32(bins / 256.0)
    top = np.float32(bins - 1)
    code = np.empty((3, w), np.int32)
    for y in range(h):
        by = y // s
        # The row's bin indices first: this loop vectorises, the scatter below cannot.
        for x in range(w):
            code[0, x] = np.int32(min(lum[y, x] * scale, top))
            code[1, x] = np.int32(min(phi[y, x] * scale, top)) + bins
            code[2, x] = np.int32(min(theta[y, x] * scale, top)) + 2 * bins
        for bx in range(nbx):
            base = (by * nbx + bx) * nb3
            x0 = bx * s
            x1 = min(x0 + s, w)
            acc = 0.0
            for x in range(x0, x1):
                flat[base + code[0, x]] += 1
                flat[base + code[1, x]] += 1
                flat[base + code[2, x]] += 1
                acc += sat[y, x]
            ssat[by, bx] += acc
            cnt[by, bx] += x1 - x0
    return hist, ssat, cnt


@numba.njit(cache=True, nogil=True)
def _center_surround_blocks(hist, ssat, cnt, rc, rq, printed_eq5, iy, ix, ey0, ey1, ex0, ex1):
    """Centre–surround histogram contrast over a grid of blocks.

    An integral histogram over the blocks lets a window of (2 rc + 1) blocks be summed
    with four look-ups per bin whatever its size (Porikli 2005). The grid it is built
    on is ``hist[iy][:, ix]`` (``iy``, ``ix`` index arrays: the identity, or a mirror
    beyond the border), read in place. D is returned for the blocks [ey0, ey1) x
    [ex0, ex1) of that grid, float32 in [0, 2].
    """
    bins = hist.shape[3]
    nb3 = 3 * bins
    nby, nbx = iy.size, ix.size
    flat = hist.reshape(hist.shape[0], hist.shape[1], nb3)
    ih = np.zeros((nby + 1, nbx + 1, nb3), np.int32)
    isat = np.zeros((nby + 1, nbx + 1), np.float64)
    icnt = np.zeros((nby + 1, nbx + 1), np.int32)
    row = np.empty(nb3, np.int32)
    for by in range(1, nby + 1):
        sy = iy[by - 1]
        rsat = 0.0
        rcnt = 0
        row[:] = 0
        for bx in range(1, nbx + 1):
            sx = ix[bx - 1]
            rsat += ssat[sy, sx]
            rcnt += cnt[sy, sx]
            isat[by, bx] = isat[by - 1, bx] + rsat
            icnt[by, bx] = icnt[by - 1, bx] + rcnt
            for k in range(nb3):
                row[k] += flat[sy, sx, k]
                ih[by, bx, k] = ih[by - 1, bx, k] + row[k]
    out = np.empty((ey1 - ey0, ex1 - ex0), np.float32)
    diff = np.empty(nb3, np.float64)
    for by in range(ey0, ey1):
        cy0 = max(by - rc, 0)
        cy1 = min(by + rc + 1, nby)
        qy0 = max(by - rq, 0)
        qy1 = min(by + rq + 1, nby)
        for bx in range(ex0, ex1):
            cx0 = max(bx - rc, 0)
            cx1 = min(bx + rc + 1, nbx)
            qx0 = max(bx - rq, 0)
            qx1 = min(bx + rq + 1, nbx)
            nc = icnt[cy1, cx1] - icnt[cy0, cx1] - icnt[cy1, cx0] + icnt[cy0, cx0]
            nq = icnt[qy1, qx1] - icnt[qy0, qx1] - icnt[qy1, qx0] + icnt[qy0, qx0]
            nr = nq - nc
            if nr <= 0 or nc <= 0:
                out[by - ey0, bx - ex0] = 0.0
                continue
            inv_c = 1.0 / nc
            inv_r = 1.0 / nr
            c11, c01, c10, c00 = ih[cy1, cx1], ih[cy0, cx1], ih[cy1, cx0], ih[cy0, cx0]
            q11, q01, q10, q00 = ih[qy1, qx1], ih[qy0, qx1], ih[qy1, qx0], ih[qy0, qx0]
            # all 3 x bins differences in one contiguous loop (it vectorises), then the
            # per-channel sums
            for k in range(nb3):
                hc = c11[k] - c01[k] - c10[k] + c00[k]
                hq = q11[k] - q01[k] - q10[k] + q00[k]
                diff[k] = abs(hc * inv_c - (hq - hc) * inv_r)
            d0 = 0.0
            d1 = 0.0
            d2 = 0.0
            for i in range(bins):
                d0 += diff[i]
                d1 += diff[bins + i]
                d2 += diff[2 * bins + i]
            msat = (isat[cy1, cx1] - isat[cy0, cx1] - isat[cy1, cx0] + isat[cy0, cx0]) * inv_c
            sg = _sigmoid(10.0 * (msat - 0.5))
            chroma = max(d1, d2)
            if printed_eq5:
                out[by - ey0, bx - ex0] = sg * d0 + (1.0 - sg) * chroma
            else:
                out[by - ey0, bx - ex0] = sg * chroma + (1.0 - sg) * d0
    return out


def _center_surround_kernel(theta, phi, lum, sat, bins, s, rc, rq, printed_eq5):
    """D on the block grid with windows clipped to the image (thesis §3.3.2.2)."""
    hist, ssat, cnt = _block_histograms(theta, phi, lum, sat, bins, s)
    nby, nbx = cnt.shape
    iy, ix = np.arange(nby), np.arange(nbx)
    return _center_surround_blocks(hist, ssat, cnt, rc, rq, printed_eq5, iy, ix, 0, nby, 0, nbx)


def _reflect_index(n: int, pad: int) -> np.ndarray:
    """Indices 0..n-1 extended by ``pad`` on both sides, mirrored without repeating the
    edge (like BORDER_REFLECT_101)."""
    idx = np.arange(-pad, n + pad)
    period = 2 * (n - 1) if n > 1 else 1
    idx = np.abs(idx) % period
    return np.where(idx >= n, period - idx, idx)


def _window_radii(shape: tuple[int, int], p: float, stride: int) -> tuple[int, int, int]:
    """Block size and the centre / surround half-widths (in blocks) for scale p."""
    long_side = max(shape)
    s = max(1, int(round(stride * long_side / 320.0)))
    side = p * long_side
    rc = max(0, int(round((side / s - 1.0) / 2.0)))
    rq = max(rc + 1, int(round((_SQRT2 * side / s - 1.0) / 2.0)))
    return s, rc, rq


def _center_surround_from_channels(theta, phi, lum, sat, p: float, cfg: PerceptionConfig):
    h, w = lum.shape
    s, rc, rq = _window_radii((h, w), p, cfg.stride)
    printed = cfg.eq5 == "printed"
    if cfg.surround == "reflect":
        # Mirror the image beyond its border so that windows near the border compare
        # like with like instead of a clipped centre with a lopsided ring. The mirror is
        # taken on the block histograms, so its cost does not grow with the padding.
        hist, ssat, cnt = _block_histograms(theta, phi, lum, sat, cfg.bins, s)
        nby, nbx = cnt.shape
        py, px = min(rq + 1, nby - 1), min(rq + 1, nbx - 1)
        iy, ix = _reflect_index(nby, py), _reflect_index(nbx, px)
        grid = _center_surround_blocks(
            hist, ssat, cnt, rc, rq, printed, iy, ix, py, py + nby, px, px + nbx
        )
        return np.ascontiguousarray(_upsample(grid, s, (h, w)))
    grid = _center_surround_kernel(theta, phi, lum, sat, cfg.bins, s, rc, rq, printed)
    return np.ascontiguousarray(_upsample(grid, s, (h, w)))


def _upsample(grid: np.ndarray, s: int, shape: tuple[int, int]) -> np.ndarray:
    if s == 1:
        return grid
    up = cv2.resize(grid, (grid.shape[1] * s, grid.shape[0] * s), interpolation=cv2.INTER_LINEAR)
    return up[: shape[0], : shape[1]]


def border_band(shape: tuple[int, int]) -> int:
    """Width in pixels of the image frame taken as background (5 % of the short side)."""
    return max(1, int(round(0.05 * min(shape))))


def _global_from_channels(theta, phi, lum, sat, contrast: str = "mean"):
    out = np.empty(lum.shape, np.float32)
    band = border_band(lum.shape) if contrast == "border" else 0
    _global_kernel(theta, phi, lum, sat, band, out)
    return out


def center_prior(shape: tuple[int, int], sigma: float) -> np.ndarray:
    """Separable Gaussian centred on the image, sigma as a fraction of each side; (H, W)
    float32 with 1 at the centre."""
    gy, gx = _prior_vectors(shape, sigma)
    return np.outer(gy, gx)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _fuse_kernel(m, d, m_scale, d_scale, m_cap, gy, gx, bc, out):
    """Eq. 6 on the scaled maps, times the separable prior gy x gx and, when ``bc`` has
    the map's shape, the boundary-connectivity factor ``bc``, in one pass.

    Parameters
    ----------
    m, d : (H, W) float32 ndarray
        Global contrast M and centre–surround contrast D on their own scales.
    m_scale, d_scale, m_cap : float32
        Factors bringing M and D to [0, 1], and the cap applied to scaled M.
    gy, gx : (H,) and (W,) float32 ndarray
        Separable centre prior (ones when off).
    bc : (H, W) or (1, 1) float32 ndarray
        Boundary-connectivity factor in [0, 1]; a (1, 1) array means off.
    out : (H, W) float32 ndarray
        Receives the fused map.

    Returns
    -------
    float
        The maximum of the map before the boundary-connectivity factor.
    """
    h, w = m.shape
    use_bc = bc.shape[0] == h and bc.shape[1] == w
    top = np.float32(0.0)
    for y in range(h):
        py = gy[y]
        for x in range(w):
            mn = min(m[y, x] * m_scale, m_cap)
            dn = d[y, x] * d_scale
            v = dn if mn < dn else math.sqrt(mn * dn)
            v = v * py * gx[x]
            top = max(top, v)
            if use_bc:
                v = v * bc[y, x]
            out[y, x] = v
    return top


@numba.njit(cache=True, nogil=True)
def fast_mbd(chan: np.ndarray, passes: int) -> np.ndarray:  # pragma: no cover - compiled
    """Minimum barrier distance of one channel from the image border (FastMBD, Zhang et
    al. 2015, Alg. 1); shared with the MB+ peer.

    The barrier of a path is the range (max - min) of the channel along it; a pixel's
    distance is the smallest barrier over the 4-connected paths that reach the border.
    FastMBD approximates it by alternating forward and backward raster scans, each
    relaxing a pixel through its two already-scanned neighbours.

    Parameters
    ----------
    chan : (H, W) float32 ndarray, H, W >= 3
    passes : int
        Raster scans (forward, backward, forward, ...).

    Returns
    -------
    (H, W) float32 ndarray
        The barrier distance (0 on the border).
    """
    h, w = chan.shape
    dist = np.full((h, w), np.inf, np.float32)
    hi = chan.copy()
    lo = chan.copy()
    for x in range(w):
        dist[0, x] = 0.0
        dist[h - 1, x] = 0.0
    for y in range(h):
        dist[y, 0] = 0.0
        dist[y, w - 1] = 0.0
    for it in range(passes):
        step = 1 if it % 2 == 0 else -1
        y0, y1 = (1, h - 1) if step == 1 else (h - 2, 0)
        x0, x1 = (1, w - 1) if step == 1 else (w - 2, 0)
        for y in range(y0, y1, step):
            for x in range(x0, x1, step):
                v = chan[y, x]
                for k in range(2):
                    ny = y - step if k == 0 else y
                    nx = x if k == 0 else x - step
                    u = max(hi[ny, nx], v)
                    lw = min(lo[ny, nx], v)
                    if u - lw < dist[y, x]:
                        dist[y, x] = u - lw
                        hi[y, x] = u
                        lo[y, x] = lw
    return dist


@numba.njit(cache=True, nogil=True)
def _barrier_kernel(planes: np.ndarray, passes: int) -> np.ndarray:  # pragma: no cover
    """:func:`fast_mbd` of each of the (C, H, W) ``planes``, summed: (H, W) float32."""
    nch, h, w = planes.shape
    total = np.zeros((h, w), np.float32)
    for c in range(nch):
        total += fast_mbd(planes[c], passes)
    return total


#: Raster scans of FastMBD (Zhang et al. 2015 use 3).
_BARRIER_PASSES = 3
#: Below this summed barrier (siRGB units) nothing is separated from the border: the
#: factor is not stretched (a flat image stays flat).
_BARRIER_FLOOR = 3.0


def boundary_connectivity(theta, phi, lum, grid: int = 50, power: float = 1.0) -> np.ndarray:
    """How hard it is to reach the image border from each pixel: the minimum barrier
    distance (FastMBD) in siRGB on a coarse grid, scaled to [0, 1].

    Background touches the border through paths of nearly constant colour, so its
    barrier is low; an object is fenced off from the border by its own outline. The
    image is area-averaged to ``grid`` pixels along its long side; the distance is
    computed in each of theta, phi and l (0–255 each), summed, divided by its maximum
    (never by less than ``_BARRIER_FLOOR``, so a flat image stays flat), raised to
    ``power`` and interpolated back to the image.

    Parameters
    ----------
    theta, phi, lum : (H, W) float32 ndarray
        siRGB channels.
    grid : int
        Long side of the grid the distance is computed on.
    power : float
        Exponent applied on the grid.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    h, w = lum.shape
    scale = min(1.0, grid / float(max(h, w)))
    gw, gh = int(round(w * scale)), int(round(h * scale))
    if min(gw, gh) < 3:
        return np.zeros((h, w), np.float32)
    # Each plane resized on its own: merging the full-size planes first cost more than
    # the barrier itself.
    small = np.stack(
        [cv2.resize(c, (gw, gh), interpolation=cv2.INTER_AREA) for c in (theta, phi, lum)]
    )
    dist = _barrier_kernel(small, _BARRIER_PASSES)
    dist *= np.float32(1.0 / max(float(dist.max()), _BARRIER_FLOOR))
    if power != 1.0:
        dist = np.power(dist, np.float32(power))
    return cv2.resize(dist, (w, h), interpolation=cv2.INTER_LINEAR)


def _prior_vectors(shape: tuple[int, int], sigma: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    if sigma <= 0:
        return np.ones(h, np.float32), np.ones(w, np.float32)
    gy = np.exp(-0.5 * ((np.arange(h) - (h - 1) / 2.0) / (sigma * h)) ** 2)
    gx = np.exp(-0.5 * ((np.arange(w) - (w - 1) / 2.0) / (sigma * w)) ** 2)
    return gy.astype(np.float32), gx.astype(np.float32)


def _fuse(m: np.ndarray, d: np.ndarray, cfg: PerceptionConfig, bc=None) -> np.ndarray:
    if cfg.scaling == "fixed":
        m_scale, d_scale, m_cap = 1.0 / 255.0, 0.5, 1.0
    else:
        # Stretch each map by its maximum, but never by less than a noise floor (one grey
        # level for M, a 2 % histogram difference for D): a flat image stays flat
        # instead of having its rounding noise stretched to 1.
        m_scale = 1.0 / max(float(m.max()), _M_FLOOR)
        d_scale = 1.0 / max(float(d.max()), _D_FLOOR)
        m_cap = 1.0
    # Eq. 6: texture-only saliency (low M, high D) passes D through; elsewhere the
    # geometric mean asks both cues to agree.
    gy, gx = _prior_vectors(m.shape, cfg.center_prior)
    if bc is None:
        bc = np.ones((1, 1), np.float32)
    final = np.empty(m.shape, np.float32)
    before_bc = _fuse_kernel(
        m, d, np.float32(m_scale), np.float32(d_scale), np.float32(m_cap), gy, gx, bc, final
    )
    if cfg.barrier > 0 or cfg.enhance > 0:
        # The product of three factors in [0, 1] is small: bring its maximum to 1, unless
        # nothing stands out in Eq. 6 times the prior (so that a flat image stays flat).
        top = float(final.max())
        if float(before_bc) >= _STRETCH_FLOOR and top > 0.0:
            final *= np.float32(1.0 / top)
    if cfg.smooth:
        k = max(3, int(round(3 * max(m.shape) / 320.0)) | 1)
        final = cv2.GaussianBlur(final, (k, k), 0)
    if cfg.enhance > 0 and float(final.max()) >= _STRETCH_FLOOR:
        final = _enhance(final, cfg.enhance)
    np.clip(final, 0.0, 1.0, out=final)
    return final


#: A fused map whose maximum stays below this holds only noise and is left unstretched.
_STRETCH_FLOOR = 0.05


#: Samples of the enhancement sigmoid over [0, 1]: linear interpolation between them is
#: within 5e-6 of the sigmoid at the steepest slope used (20).
_SIGMOID_STEPS = 1024


@numba.njit(cache=True, nogil=True, fastmath=True)
def _enhance_kernel(sal, scale, tau, slope, out):
    """``out = sigmoid(slope (sal * scale - tau))`` per pixel (``sal * scale`` in [0, 1],
    the sigmoid interpolated from a table); returns (min, max)."""
    n = _SIGMOID_STEPS
    table = np.empty(n + 2, np.float32)
    for i in range(n + 2):
        table[i] = 1.0 / (1.0 + math.exp(-slope * (i / n - tau)))
    h, w = sal.shape
    lo = np.float32(np.inf)
    hi = np.float32(-np.inf)
    step = scale * np.float32(n)
    for y in range(h):
        for x in range(w):
            t = min(sal[y, x] * step, np.float32(n))
            i = int(t)
            v = table[i] + (t - np.float32(i)) * (table[i + 1] - table[i])
            out[y, x] = v
            lo = min(lo, v)
            hi = max(hi, v)
    return lo, hi


def _enhance(sal: np.ndarray, slope: float) -> np.ndarray:
    """Contrast enhancement: ``sigmoid(slope (s - tau))`` with tau Otsu's threshold of
    the map (on its 8-bit version scaled by its maximum), then min–max stretched to
    [0, 1] (after MB+, Zhang et al. 2015). Pixels well below the threshold go to 0, so
    the background is flat.

    Parameters
    ----------
    sal : (H, W) float32 ndarray, non-negative
    slope : float
        Steepness of the sigmoid on the [0, 1]-scaled map.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]; ``sal`` itself when it is constant.
    """
    top = float(sal.max())
    if top <= 0.0:
        return sal
    scale = np.float32(1.0 / top)
    s8 = cv2.convertScaleAbs(sal, alpha=255.0 / top)
    tau, _ = cv2.threshold(s8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    out = np.empty(sal.shape, np.float32)
    lo, hi = _enhance_kernel(sal, scale, np.float32(tau / 255.0), np.float32(slope), out)
    if hi - lo < 1e-6:
        return sal
    out -= np.float32(lo)
    out *= np.float32(1.0 / (hi - lo))
    return out


def saliency_from_channels(theta, phi, lum, sat, p: float, cfg: PerceptionConfig):
    """Saliency map from precomputed siRGB channels; returns (final, M, D).

    Used by :func:`curiosa.extract_objects` so the colour conversion is done once.
    """
    m = _global_from_channels(theta, phi, lum, sat, cfg.contrast)
    d = _center_surround_from_channels(theta, phi, lum, sat, p, cfg)
    bc = None
    if cfg.barrier > 0:
        bc = boundary_connectivity(theta, phi, lum, cfg.barrier_grid, cfg.barrier)
    return _fuse(m, d, cfg, bc), m, d


def global_saliency(image: np.ndarray, contrast: str = "mean") -> np.ndarray:
    """Global colour saliency M of Eq. 1–3.

    Each pixel's distance to a reference colour in chromaticity (phi, theta) and in
    intensity l, blended per pixel by ``sigmoid(10 (C_c - 0.5))`` of its saturation.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    contrast : {"mean", "border"}
        Reference colour: the image mean (Eq. 1–2) or the mean of the image's border
        frame (5 % of the short side), an estimate of the background.

    Returns
    -------
    (H, W) float32 ndarray in [0, 255 * sqrt(2)]
        Unnormalised M (siRGB units).
    """
    if contrast not in ("mean", "border"):
        raise ParameterError(f"contrast must be 'mean' or 'border', got {contrast!r}")
    return _global_from_channels(*sirgb_and_saturation(image), contrast)


def center_surround(
    image: np.ndarray, p: float = 0.4, *, config: str | PerceptionConfig = "default", **params
) -> np.ndarray:
    """Local centre–surround saliency D of Eq. 4–5.

    For every pixel, the normalised histograms of the square window P (side ``p`` times
    the long side) and of the ring around it (side sqrt(2) larger, same area) are compared
    by L1 distance in l, phi and theta; the chromatic and intensity distances are blended
    by the window's mean saturation.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    p : float in (0, 1]
        Visual attention scale: window side as a fraction of the image's long side.
    config : str or PerceptionConfig
        Parameter set; ``bins``, ``eq5`` and ``stride`` may be overridden by keyword.

    Returns
    -------
    (H, W) float32 ndarray in [0, 2]
    """
    cfg = resolve_config(config, **params)
    return _center_surround_from_channels(*sirgb_and_saturation(image), check_p(p), cfg)


def saliency_map(
    image: np.ndarray, p: float = 0.4, *, config: str | PerceptionConfig = "default", **params
) -> np.ndarray:
    """Saliency map of thesis §3.3.2: Eq. 3 and Eq. 5 fused by Eq. 6, then smoothed
    (``default``: times a centre prior and the boundary connectivity, then enhanced).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image (greyscale, RGBA and float images in [0, 1] are converted).
    p : float in (0, 1], default 0.4
        Visual attention scale (side of the centre window as a fraction of the long
        side): larger p favours larger structures.
    config : str or PerceptionConfig
        Parameter set: a name of ``curiosa.CONFIGS`` ("default", "thesis", "robot",
        "robot-mbd", "tabletop") or a :class:`~curiosa.config.PerceptionConfig`.
    **params
        Overrides of single parameters: ``bins``, ``eq5``, ``scaling``, ``stride``,
        ``smooth``, ``contrast``, ``center_prior``, ``barrier``, ``barrier_grid``,
        ``enhance``.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
        1 is most salient.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((120, 160, 3), 128, np.uint8)
    >>> img[40:80, 60:100] = (220, 30, 30)
    >>> sal = saliency_map(img)
    >>> bool(sal[60, 80] > sal[5, 5])
    True
    """
    cfg = resolve_config(config, **params)
    img = as_rgb_image(image)
    final, _, _ = saliency_from_channels(*sirgb_and_saturation(img), check_p(p), cfg)
    return final
