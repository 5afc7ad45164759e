"""Fast segmentation in siRGB (thesis §3.4.1, Appendix A Algorithm 3; spec §3).

One raster pass over the image with the 4-neighbourhood: a pixel joins the region of its
left or upper neighbour when the hybrid distance (Eq. 8) is below ``delta``, else it
starts a region; where its two neighbours belong to different regions that are closer
than ``delta``, the two regions are merged (union–find). Every region keeps its pixel
count and running mean intensity and chromaticity.

The hybrid distance weighs chromaticity by the chromatic activation alpha (Eq. 7, with
the spec's cosine correction) of the pair's mean intensity: in dark regions, where the
chromaticity of a pixel is noise, intensity decides; in well-lit ones chromaticity, which
shadows and highlights leave unchanged, decides. With ``grey_chroma`` > 0 (``default``)
alpha also shrinks when both colours lie near the grey axis, where chromaticity is
noise at any intensity: a grey statue on a grey wall is told apart by intensity.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._validate import as_rgb_image
from .color import BLACK_PHI as _GREY_PHI
from .color import BLACK_THETA as _GREY_THETA
from .color import sirgb_and_saturation
from .config import PerceptionConfig, resolve_config
from .errors import ParameterError


@numba.njit(cache=True, nogil=True, inline="always")
def chromatic_activation(x, a, b, c):
    """alpha(x) of Eq. 7 (corrected): 0 below a, c above b, a cosine ramp between."""
    if x <= a:
        return 0.0
    if x >= b:
        return c
    return 0.5 * c - 0.5 * c * math.cos((x - a) * math.pi / (b - a))


@numba.njit(cache=True, nogil=True, inline="always")
def hybrid_distance(l1, p1, t1, l2, p2, t2, a, b, c):
    """d_h of Eq. 8–10 between two siRGB colours (all channels in [0, 255])."""
    al = chromatic_activation((l1 + l2) * (0.5 / 255.0), a, b, c)
    dp = p1 - p2
    dt = t1 - t2
    return (1.0 - al) * abs(l1 - l2) + al * math.sqrt(dp * dp + dt * dt)


_ALPHA_STEPS = 1024


@numba.njit(cache=True, nogil=True)
def _alpha_table(a, b, c):
    """alpha(x) sampled at x = i / _ALPHA_STEPS (the pixel loop looks it up, no cos)."""
    t = np.empty(_ALPHA_STEPS + 1, np.float32)
    for i in range(_ALPHA_STEPS + 1):
        t[i] = chromatic_activation(i / _ALPHA_STEPS, a, b, c)
    return t


@numba.njit(cache=True, nogil=True, inline="always")
def _dist(l1, p1, t1, l2, p2, t2, lut, g0):
    # x = (l1 + l2) / 2 / 255 in [0, 1] -> table index.
    al = lut[int((l1 + l2) * (_ALPHA_STEPS / 510.0) + 0.5)]
    if g0 > 0.0:
        # Between two near-grey colours chromaticity is noise whatever the intensity:
        # let intensity decide there, in proportion to the more chromatic colour's
        # distance from grey (the thesis's alpha looks at intensity only). A grey and a
        # saturated colour are still told apart by chromaticity.
        c1 = (p1 - _GREY_PHI) ** 2 + (t1 - _GREY_THETA) ** 2
        c2 = (p2 - _GREY_PHI) ** 2 + (t2 - _GREY_THETA) ** 2
        cmax = max(c1, c2)
        if cmax < g0 * g0:
            al *= math.sqrt(cmax) / g0
    dp = p1 - p2
    dt = t1 - t2
    return (1.0 - al) * abs(l1 - l2) + al * math.sqrt(dp * dp + dt * dt)


@numba.njit(cache=True, nogil=True, inline="always")
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True, inline="always")
def _union(parent, cnt, ml, mp, mt, i, j):
    # Keep the larger region's root so find paths stay short; means are count-weighted.
    if cnt[i] < cnt[j]:
        i, j = j, i
    parent[j] = i
    n = cnt[i] + cnt[j]
    wi = cnt[i] / n
    wj = cnt[j] / n
    ml[i] = wi * ml[i] + wj * ml[j]
    mp[i] = wi * mp[i] + wj * mp[j]
    mt[i] = wi * mt[i] + wj * mt[j]
    cnt[i] = n
    return i


@numba.njit(cache=True, nogil=True, inline="always")
def _add_pixel(cnt, ml, mp, mt, r, lv, pv, tv):
    n = cnt[r] + 1.0
    cnt[r] = n
    inv = 1.0 / n
    ml[r] += (lv - ml[r]) * inv
    mp[r] += (pv - mp[r]) * inv
    mt[r] += (tv - mt[r]) * inv


@numba.njit(cache=True, nogil=True)
def _segment_kernel(
    theta, phi, lum, delta, a, b, c, region_mode, min_px, merge_delta, labels, g0
):
    h, w = lum.shape
    n = h * w
    lut = _alpha_table(a, b, c)
    parent = np.empty(n, np.int32)
    # Region statistics are written when a region starts, so they need no zeroing.
    cnt = np.empty(n, np.float64)
    ml = np.empty(n, np.float64)
    mp = np.empty(n, np.float64)
    mt = np.empty(n, np.float64)
    nreg = 0
    for y in range(h):
        prev = -1  # root of the left neighbour: the region the previous pixel joined
        up_label = -1  # the last upper label looked up, and its root
        up_root = -1
        for x in range(w):
            lv = lum[y, x]
            pv = phi[y, x]
            tv = theta[y, x]
            rl = prev
            ru = -1
            if y > 0:
                lab = labels[y - 1, x]
                if lab != up_label:
                    up_label = lab
                    up_root = _find(parent, lab)
                ru = up_root
            if rl >= 0 and ru >= 0 and rl != ru:
                # Algorithm 3's merge: the two neighbouring regions are alike.
                if _dist(ml[rl], mp[rl], mt[rl], ml[ru], mp[ru], mt[ru], lut, g0) < merge_delta:
                    rl = _union(parent, cnt, ml, mp, mt, rl, ru)
                    ru = rl
                    up_label = -1  # roots changed: look the next upper label up again
            target = -1
            if rl >= 0 and ru >= 0 and rl != ru:
                # Two distinct regions: join the nearer if it is close enough.
                if region_mode:
                    dl = _dist(lv, pv, tv, ml[rl], mp[rl], mt[rl], lut, g0)
                    du = _dist(lv, pv, tv, ml[ru], mp[ru], mt[ru], lut, g0)
                else:
                    dl = _dist(lv, pv, tv, lum[y, x - 1], phi[y, x - 1], theta[y, x - 1], lut, g0)
                    du = _dist(lv, pv, tv, lum[y - 1, x], phi[y - 1, x], theta[y - 1, x], lut, g0)
                if dl <= du and dl < delta:
                    target = rl
                elif du < dl and du < delta:
                    target = ru
            elif rl >= 0 or ru >= 0:
                r = rl if rl >= 0 else ru
                if region_mode:
                    d = _dist(lv, pv, tv, ml[r], mp[r], mt[r], lut, g0)
                else:
                    d = 1e30
                    if x > 0:
                        d = _dist(
                            lv, pv, tv, lum[y, x - 1], phi[y, x - 1], theta[y, x - 1], lut, g0
                        )
                    if y > 0:
                        d = min(
                            d,
                            _dist(
                                lv, pv, tv, lum[y - 1, x], phi[y - 1, x], theta[y - 1, x], lut, g0
                            ),
                        )
                if d < delta:
                    target = r
            if target < 0:
                target = nreg
                parent[target] = target
                cnt[target] = 1.0
                ml[target] = lv
                mp[target] = pv
                mt[target] = tv
                nreg += 1
            else:
                _add_pixel(cnt, ml, mp, mt, target, lv, pv, tv)
            labels[y, x] = target
            prev = target

    if min_px > 1:
        _absorb_small_regions(labels, parent, cnt, ml, mp, mt, nreg, min_px, lut, g0)

    # Flatten to consecutive labels in raster order of first appearance.
    remap = np.full(nreg, -1, np.int32)
    for i in range(nreg):
        parent[i] = _find(parent, i)
    nlab = 0
    for y in range(h):
        for x in range(w):
            r = parent[labels[y, x]]
            if remap[r] < 0:
                remap[r] = nlab
                nlab += 1
            labels[y, x] = remap[r]
    return nlab


@numba.njit(cache=True, nogil=True)
def _absorb_small_regions(labels, parent, cnt, ml, mp, mt, nreg, min_px, lut, g0):
    """Merge every region smaller than min_px pixels into its nearest adjacent region.

    The pixel grid is scanned once for pairs of 4-adjacent pixels of different regions;
    the merging rounds then only walk that edge list.
    """
    h, w = labels.shape
    # The raster pass left provisional ids; with every pixel on its region's root the
    # scan below lists only pairs of distinct regions (several times fewer).
    for y in range(h):
        for x in range(w):
            labels[y, x] = _find(parent, labels[y, x])
    cap = 2 * h * w
    ea = np.empty(cap, np.int32)
    eb = np.empty(cap, np.int32)
    ne = 0
    # A boundary repeats its pair pixel after pixel: a pair equal to the one met just
    # before in the same direction (the pixel above for left-right pairs, the pixel to
    # the left for up-down pairs) is not listed again. The first occurrence of every
    # pair keeps its place, so the rounds below choose the same neighbours.
    last_a = np.full(w, -1, np.int32)  # left-right pair at (y - 1, x)
    last_b = np.full(w, -1, np.int32)
    for y in range(h):
        va = -1  # up-down pair at (y, x - 1)
        vb = -1
        for x in range(w):
            r = labels[y, x]
            if x + 1 < w:
                q = labels[y, x + 1]
                if q != r and not (last_a[x] == r and last_b[x] == q):
                    ea[ne] = r
                    eb[ne] = q
                    ne += 1
                last_a[x] = r
                last_b[x] = q
            if y + 1 < h:
                q = labels[y + 1, x]
                if q != r and not (va == r and vb == q):
                    ea[ne] = r
                    eb[ne] = q
                    ne += 1
                va = r
                vb = q
    root_of = np.empty(nreg, np.int32)
    best = np.empty(nreg, np.int32)
    bestd = np.empty(nreg, np.float64)
    for _ in range(8):
        n_small = 0
        for i in range(nreg):
            r = _find(parent, i)
            root_of[i] = r
            if r == i and cnt[i] < min_px:
                n_small += 1
        if n_small == 0:
            break
        best[:] = -1
        bestd[:] = 1e30
        k = 0
        for e in range(ne):
            r = root_of[ea[e]]
            q = root_of[eb[e]]
            if r == q:
                continue  # merged already: drop the edge from later rounds
            ea[k] = r
            eb[k] = q
            k += 1
            small_r = cnt[r] < min_px
            small_q = cnt[q] < min_px
            if not (small_r or small_q):
                continue
            d = _dist(ml[r], mp[r], mt[r], ml[q], mp[q], mt[q], lut, g0)
            if small_r and d < bestd[r]:
                bestd[r] = d
                best[r] = q
            if small_q and d < bestd[q]:
                bestd[q] = d
                best[q] = r
        ne = k
        merged = 0
        for r in range(nreg):
            if best[r] >= 0 and root_of[r] == r and cnt[r] < min_px:
                rr = _find(parent, r)
                qq = _find(parent, best[r])
                if rr != qq:
                    _union(parent, cnt, ml, mp, mt, rr, qq)
                    merged += 1
        if merged == 0:
            break


def segment_channels(theta, phi, lum, cfg: PerceptionConfig) -> np.ndarray:
    """Algorithm 3 on precomputed siRGB channels; (H, W) int32 labels."""
    if cfg.a > cfg.b and not (cfg.a == 1.0):
        raise ParameterError(f"segmentation needs a <= b (got a={cfg.a}, b={cfg.b})")
    h, w = lum.shape
    labels = np.empty((h, w), np.int32)
    min_px = int(cfg.min_size * h * w)
    _segment_kernel(
        theta,
        phi,
        lum,
        float(cfg.delta),
        float(cfg.a),
        float(cfg.b),
        float(cfg.c),
        cfg.compare == "region",
        min_px,
        float(cfg.delta * cfg.merge),
        labels,
        float(cfg.grey_chroma),
    )
    return labels


def segment(
    image: np.ndarray, *, config: str | PerceptionConfig = "default", **params
) -> np.ndarray:
    """Segment an RGB image into regions homogeneous in siRGB (Algorithm 3).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    config : str or PerceptionConfig
        Parameter set: a name of ``curiosa.CONFIGS`` ("default", "thesis", "robot",
        "robot-mbd", "tabletop") or a :class:`~curiosa.config.PerceptionConfig`.
    **params
        Overrides: ``delta`` (threshold on the hybrid distance, 0–255 units), ``a``,
        ``b``, ``c`` (Eq. 7, in [0, 1], a <= b), ``compare`` (``"pixel"`` as in the
        thesis or ``"region"``: the pixel is compared with the neighbouring region's
        running mean), ``min_size`` (fraction of the image below which a region is
        merged into its nearest neighbour; 0 = off), ``grey_chroma`` (chromatic distance
        from the grey axis below which intensity takes over from chromaticity; 0 = off).

    Returns
    -------
    (H, W) int32 ndarray
        Region labels 0 .. n-1, numbered in raster order of first appearance. Every
        region is 8-connected: pixels join their left or upper neighbour, and the merge
        of Algorithm 3 joins the regions of those two neighbours, which touch diagonally.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((20, 20, 3), np.uint8); img[:, 10:] = (200, 40, 40)
    >>> int(segment(img).max()) + 1
    2
    """
    cfg = resolve_config(config, **params)
    theta, phi, lum, _ = sirgb_and_saturation(as_rgb_image(image))
    return segment_channels(theta, phi, lum, cfg)
