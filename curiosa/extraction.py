"""Salient object extraction (thesis §3.4.2, Eq. 11; spec §4).

The image is segmented; every segment whose saliency is high enough (and, in the
thesis configuration, varied enough) is kept; the kept segments' connected components
larger than ``min_area`` of the image are the salient objects, several per image when
several stand out. Each object becomes a :class:`Fragment`.

With ``split`` > 0 (the ``robot`` presets), a component is first cut into the objects it
joins when a higher threshold on its segments' saliency makes it fall apart into several
large parts (:func:`_split`): in cluttered views a salient object often touches another
one or a salient stretch of background, and the adaptive threshold then returns them as
one fragment.

With ``compact`` > 0 (``tabletop``), a fragment that sprawls is then
cut to its compact cores (:func:`_compact`): a salient stretch of a textured table, or an
object's shadow, hangs on the object by thin bridges that an opening removes.

With ``rescan`` > 0 (``robot-mbd``), the extraction takes further looks (:func:`_rescan`):
the segments selected so far are inhibited and the rest is thresholded again against its
own mean saliency, so an object outshone by a larger, more salient one is found too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numba
import numpy as np

from ._validate import MIN_SIDE, as_rgb_image, check_p
from .color import sirgb_and_saturation
from .config import PerceptionConfig, resolve_config
from .errors import ParameterError
from .saliency import saliency_from_channels
from .segmentation import _find, segment_channels

# A map whose maximum stays below this (on [0, 1]) holds only noise.
_NOTHING_STANDS_OUT = 0.05


@dataclass
class Fragment:
    """One salient object cut out of an image.

    Attributes
    ----------
    mask : (H, W) bool ndarray
        The object's pixels in the source image.
    bbox : tuple of int
        ``(x, y, w, h)`` of the mask's bounding box.
    area : int
        Number of pixels in the mask.
    mean_saliency : float
        Mean of the saliency map over the mask, in [0, 1].
    segments : list of int
        Labels (in the segmentation) of the segments that make up the object.
    image : (H, W, 3) uint8 ndarray
        The source image (a reference, not a copy).
    """

    mask: np.ndarray
    bbox: tuple[int, int, int, int]
    area: int
    mean_saliency: float
    segments: list[int] = field(default_factory=list)
    image: np.ndarray | None = field(default=None, repr=False)

    def crop(self, masked: bool = True, background: int = 0) -> np.ndarray:
        """The object's bounding box cut from the source image.

        Parameters
        ----------
        masked : bool
            Paint pixels outside the object with ``background`` (the cut-out the thesis
            learns from); False returns the plain rectangle.
        background : int in [0, 255]

        Returns
        -------
        (h, w, 3) uint8 ndarray
        """
        if self.image is None:
            raise ValueError("this fragment has no source image attached")
        x, y, w, h = self.bbox
        out = self.image[y : y + h, x : x + w].copy()
        if masked:
            out[~self.mask[y : y + h, x : x + w]] = background
        return out

    def crop_mask(self) -> np.ndarray:
        """The mask inside the bounding box, (h, w) bool."""
        x, y, w, h = self.bbox
        return self.mask[y : y + h, x : x + w].copy()

    def to_dict(self) -> dict:
        """JSON-ready summary (no pixel data)."""
        return {
            "bbox": [int(v) for v in self.bbox],
            "area": int(self.area),
            "mean_saliency": round(float(self.mean_saliency), 4),
            "segments": len(self.segments),
        }


@dataclass
class Extraction:
    """Everything :func:`extract` computed for one image (for reports and debugging).

    Attributes
    ----------
    fragments : list of Fragment
    saliency : (H, W) float32 in [0, 1]
        Final saliency map (Eq. 6).
    labels : (H, W) int32
        Segmentation.
    selected : (H, W) bool
        Union of the segments kept by Eq. 11, in every look (before the area filter).
    global_map, local_map : (H, W) float32
        M (Eq. 3, 0–255) and D (Eq. 5, 0–2).
    p : float
        The attention scale used.
    """

    fragments: list[Fragment]
    saliency: np.ndarray
    labels: np.ndarray
    selected: np.ndarray
    global_map: np.ndarray
    local_map: np.ndarray
    p: float


@numba.njit(cache=True, nogil=True)
def _segment_stats(labels, sal, nlab, band=0):
    """Per segment label: pixel count, mean and variance of ``sal``, and the number of its
    pixels inside the image's border frame of ``band`` pixels (one pass)."""
    cnt = np.zeros(nlab, np.float64)
    s1 = np.zeros(nlab, np.float64)
    s2 = np.zeros(nlab, np.float64)
    edge = np.zeros(nlab, np.float64)
    h, w = labels.shape
    for y in range(h):
        row_in_band = y < band or y >= h - band
        for x in range(w):
            k = labels[y, x]
            v = sal[y, x]
            cnt[k] += 1.0
            s1[k] += v
            s2[k] += v * v
            if row_in_band or x < band or x >= w - band:
                edge[k] += 1.0
    mean = s1 / np.maximum(cnt, 1.0)
    var = s2 / np.maximum(cnt, 1.0) - mean * mean
    return cnt, mean, np.maximum(var, 0.0), edge


def select_segments(labels: np.ndarray, sal: np.ndarray, cfg: PerceptionConfig) -> np.ndarray:
    """Eq. 11: boolean per segment label, True where the segment is salient."""
    return _select(labels, sal, cfg)[0]


def _select(labels: np.ndarray, sal: np.ndarray, cfg: PerceptionConfig):
    """Eq. 11's selection, every segment's mean saliency and pixel count, and which
    segments pass the tests other than the mean's (variance, border cut)."""
    from .saliency import border_band

    nlab = int(labels.max()) + 1
    cnt, mean, var, edge = _segment_stats(labels, sal, nlab, border_band(labels.shape))
    others = np.ones(nlab, bool)
    if cfg.t_var > 0:
        others &= var * (255.0**2) > cfg.t_var
    if cfg.border_cut < 1.0:
        others &= edge / np.maximum(cnt, 1.0) <= cfg.border_cut
    if cfg.threshold == "absolute":
        keep = mean > cfg.t_s
    else:
        # the image mean from the per-segment sums (same value as sal.mean(), one pass less)
        keep = mean > cfg.t_s * float((mean * cnt).sum() / max(cnt.sum(), 1.0))
    return keep & others, mean, cnt, others


def _rescan(image, labels, sal, cfg, keep, seg_mean, cnt, others, frags):
    """``cfg.rescan`` further looks (see :class:`PerceptionConfig`): each thresholds the
    segments not yet selected against their own mean saliency and adds the grown
    selection's fragments that are not an earlier fragment found again (IoU above
    :data:`RESCAN_SAME`). Returns the grown selection."""
    for _ in range(cfg.rescan):
        rest = ~keep
        if not rest.any():
            break
        mu = float((seg_mean[rest] * cnt[rest]).sum() / max(cnt[rest].sum(), 1.0))
        more = rest & others & (seg_mean > cfg.t_s * mu)
        if not more.any():
            break
        keep = keep | more
        found = list(frags)
        for f in _fragments_from_selection(image, labels, sal, keep, cfg, seg_mean, cnt)[0]:
            if not any(_same_fragment(f, g) for g in found):
                frags.append(f)
    return keep


#: A later look's fragment whose IoU with an earlier one is above this is the same thing
#: found again, and is not added: of two fragments of one object in one image, only one
#: may join the object's group (Algorithm 1), so the other would go to a wrong group.
RESCAN_SAME = 0.5


def _same_fragment(f: Fragment, g: Fragment, iou: float = RESCAN_SAME) -> bool:
    """Whether two fragments of one image overlap by more than ``iou``."""
    fx, fy, fw, fh = f.bbox
    gx, gy, gw, gh = g.bbox
    if fx >= gx + gw or gx >= fx + fw or fy >= gy + gh or gy >= fy + fh:
        return False
    inter = int(np.count_nonzero(f.mask & g.mask))
    return inter > iou * (f.area + g.area - inter)


@numba.njit(cache=True, nogil=True, inline="always")
def _link(parent, a, b):
    """Join the sets of ``a`` and ``b`` under the smaller root; return that root (the
    numbering in raster order of first appearance depends on the smaller root winning)."""
    ra, rb = _find(parent, a), _find(parent, b)
    if ra != rb:
        parent[max(ra, rb)] = min(ra, rb)
    return min(ra, rb)


@numba.njit(cache=True, nogil=True, inline="always")
def _add_pair(codes, nc, last, a, b, nlab):
    """Write the code of the label pair (a, b) unless it is the one written last (a pair
    recurs all along its boundary); return the new count and last code."""
    c = min(a, b) * nlab + max(a, b)
    if c != last:
        codes[nc] = c
        nc += 1
    return nc, c


@numba.njit(cache=True, nogil=True)
def _selection_components(labels, keep, sal, with_pairs=False):
    """8-connected components of the kept segments, computed on the segment graph.

    A segment is connected, so two kept segments lie in one component exactly when a
    chain of 8-adjacent kept segments joins them: a union–find over labels replaces the
    pixel labelling. Returns the component image (int32, 0 outside the selection,
    components numbered from 1 in raster order of their first pixel, like OpenCV), each
    label's component, per component its area, saliency sum and bounding box
    ``(x0, y0, x1, y1)``, inclusive, and the pairs of 8-adjacent kept labels, each once,
    as codes ``a * n_labels + b`` (a < b, sorted; the split's graph, :func:`_split_boxed`;
    empty unless ``with_pairs``).
    """
    h, w = labels.shape
    nlab = keep.size
    parent = np.arange(nlab)
    codes = np.empty(4 * h * w if with_pairs else 0, np.int64)
    nc = 0
    last = np.int64(-1)  # runs of one pair along a boundary are written once
    for y in range(h):
        for x in range(w):
            a = labels[y, x]
            if not keep[a]:
                continue
            # the 4 neighbours not yet visited (right, and the three below) cover
            # every 8-adjacency once
            if x + 1 < w:
                b = labels[y, x + 1]
                if b != a and keep[b]:
                    _link(parent, a, b)
                    if with_pairs:
                        nc, last = _add_pair(codes, nc, last, a, b, nlab)
            if y + 1 < h:
                for dx in range(-1, 2):
                    xx = x + dx
                    if 0 <= xx < w:
                        b = labels[y + 1, xx]
                        if b != a and keep[b]:
                            _link(parent, a, b)
                            if with_pairs:
                                nc, last = _add_pair(codes, nc, last, a, b, nlab)
    comp_of = np.zeros(nlab, np.int32)
    root_id = np.zeros(nlab, np.int32)
    n = 0
    area = np.zeros(nlab + 1, np.int64)
    ssum = np.zeros(nlab + 1, np.float64)
    box = np.empty((nlab + 1, 4), np.int64)
    comp = np.zeros((h, w), np.int32)
    for y in range(h):
        for x in range(w):
            a = labels[y, x]
            if not keep[a]:
                continue
            c = comp_of[a]
            if c == 0:
                r = _find(parent, a)
                c = root_id[r]
                if c == 0:
                    n += 1
                    c = n
                    root_id[r] = c
                    box[c, 0] = x
                    box[c, 1] = y
                    box[c, 2] = x
                    box[c, 3] = y
                comp_of[a] = c
            comp[y, x] = c
            area[c] += 1
            ssum[c] += sal[y, x]
            if x < box[c, 0]:
                box[c, 0] = x
            if x > box[c, 2]:
                box[c, 2] = x
            if y > box[c, 3]:
                box[c, 3] = y
    return comp, comp_of, area[: n + 1], ssum[: n + 1], box[: n + 1], np.unique(codes[:nc])


@numba.njit(cache=True, nogil=True)
def _split_level(mean, cnt, ea, eb, step, min_px):
    """The level search of :func:`_split` on a graph of nodes (each with its mean
    saliency ``mean`` and pixel count ``cnt``) and edges ``ea[i]``–``eb[i]`` (each pair
    once): the threshold is raised from the least salient node in steps of ``step`` until
    the nodes above it no longer form exactly one part larger than ``min_px``.

    Returns ``(t, npart, part, size)``: the last level tried, the number of parts larger
    than ``min_px`` there (< 2: the graph does not fall apart; 0 also when no level was
    tried), the union–find of the nodes above ``t`` (a part's root is the node ``k`` with
    ``part[k] == k``) and each root's pixel count.
    """
    nn = mean.size
    vals = np.unique(mean)
    t = max(vals[0], 1e-3)
    top = vals[-1]
    seen = -np.inf  # the last level whose parts were counted
    npart = 0
    part = np.arange(nn)
    size = np.zeros(nn, np.int64)
    while t * step < top:
        t *= step
        changed = False
        for v in vals:
            if v > seen and v <= t:
                changed = True
                break
        if not changed:
            continue  # no node dropped out since `seen`: the parts are unchanged
        seen = t
        for k in range(nn):
            part[k] = k
            size[k] = 0
        for e in range(ea.size):
            a, b = ea[e], eb[e]
            if mean[a] > t and mean[b] > t:
                _link(part, a, b)
        for k in range(nn):
            if mean[k] > t:
                size[_find(part, k)] += cnt[k]
        npart = 0
        for k in range(nn):
            if mean[k] > t and part[k] == k and size[k] > min_px:
                npart += 1
        if npart != 1:
            break
    return t, npart, part, size


@numba.njit(cache=True, nogil=True)
def _paint_seeds(node, mean, t, part, size, min_px):
    """The seed image of a level search (:func:`_split_level`): ``node`` (H, W) holds
    each pixel's node (-1: none); the pixels of the nodes above ``t`` whose part is larger
    than ``min_px`` get their part's id, 1..n in raster order of the part's first pixel.
    Returns the seeds (int32) and n."""
    h, w = node.shape
    seeds = np.zeros((h, w), np.int32)
    pid = np.zeros(mean.size, np.int32)
    n = 0
    for y in range(h):
        for x in range(w):
            k = node[y, x]
            if k < 0 or mean[k] <= t:
                continue
            r = _find(part, k)
            if size[r] <= min_px:
                continue
            if pid[r] == 0:
                n += 1
                pid[r] = n
            seeds[y, x] = pid[r]
    return seeds, n


@numba.njit(cache=True, nogil=True)
def _split_seeds(m, lab, seg_mean, step, min_px):
    """The first level at which ``m`` falls apart (see :func:`_split`), on a graph.

    The nodes are the 8-connected runs of one segment label inside ``m``; a threshold
    keeps whole nodes, so the pixel components of ``m & (mean > t)`` are the components
    of the node graph restricted to the nodes above ``t`` and their sizes are sums of
    node sizes: every level costs a pass over the node edges, not over the pixels.

    Returns the seed image (int32, part ids 1..n in raster order of their first pixel,
    0 elsewhere) and n; n < 2 means ``m`` does not fall apart.
    """
    h, w = m.shape
    npx = 0
    for y in range(h):
        for x in range(w):
            if m[y, x]:
                npx += 1
    # One raster pass: provisional run ids (1-based) joined by a union-find when two
    # earlier neighbours of one label meet, and the pairs of neighbours of two labels.
    prov = np.zeros((h, w), np.int32)
    parent = np.zeros(npx + 1, np.int32)  # a run per pixel at worst
    pcnt = np.zeros(npx + 1, np.int64)
    ea = np.empty(4 * npx, np.int32)
    eb = np.empty(4 * npx, np.int32)
    other = np.empty(4, np.int32)
    ne = 0
    nprov = 0
    for y in range(h):
        for x in range(w):
            if not m[y, x]:
                continue
            lv = lab[y, x]
            cur = 0
            no = 0
            # the four neighbours already visited: left, up-left, up, up-right
            for j in range(4):
                yy = y if j == 0 else y - 1
                xx = x - 1 if j < 2 else (x if j == 2 else x + 1)
                if yy < 0 or xx < 0 or xx >= w or not m[yy, xx]:
                    continue
                q = prov[yy, xx]
                if lab[yy, xx] == lv:
                    if cur == 0:
                        cur = q
                    elif q != cur:
                        # carry the root on, so the next pixels meet equal ids
                        cur = _link(parent, cur, q)
                else:
                    other[no] = q
                    no += 1
            if cur == 0:
                nprov += 1
                cur = nprov
                parent[cur] = cur
            prov[y, x] = cur
            pcnt[cur] += 1
            for i in range(no):
                ea[ne] = cur
                eb[ne] = other[i]
                ne += 1
    # runs -> nodes 0..nn-1
    node_of = np.full(nprov + 1, -1, np.int32)
    cnt = np.zeros(nprov + 1, np.int64)
    mean = np.zeros(nprov + 1, np.float64)
    nn = 0
    for y in range(h):
        for x in range(w):
            q = prov[y, x]
            if q == 0:
                continue
            r = _find(parent, q)
            if node_of[r] < 0:
                node_of[r] = nn
                mean[nn] = seg_mean[lab[y, x]]
                nn += 1
    for q in range(1, nprov + 1):
        k = node_of[_find(parent, q)]
        node_of[q] = k
        cnt[k] += pcnt[q]
    # node pairs, each once: the levels below walk this list
    code = np.empty(ne, np.int64)
    for e in range(ne):
        a, b = node_of[ea[e]], node_of[eb[e]]
        code[e] = min(a, b) * nn + max(a, b)
    code = np.unique(code)
    ne = code.size
    for e in range(ne):
        ea[e] = code[e] // nn
        eb[e] = code[e] % nn
    t, npart, part, size = _split_level(mean[:nn], cnt[:nn], ea[:ne], eb[:ne], step, min_px)
    if npart < 2:
        return np.zeros((h, w), np.int32), npart
    node = np.full((h, w), -1, np.int64)
    for y in range(h):
        for x in range(w):
            if prov[y, x] != 0:
                node[y, x] = node_of[prov[y, x]]
    return _paint_seeds(node, mean[:nn], t, part, size, min_px)


@numba.njit(cache=True, nogil=True)
def _split_seeds_graph(lab, segs, seg_mean, seg_cnt, ea, eb, step, min_px):
    """:func:`_split_seeds` for a whole component, from the segment graph.

    A component of the selection is a union of whole segments, and a segment is
    8-connected, so its nodes are its segments ``segs`` (sorted label ids; ``seg_cnt``
    their pixel counts) and its edges the 8-adjacent pairs ``ea``–``eb`` among them
    (label ids, each pair once): the level search costs no pixel pass, and only a
    component that falls apart is scanned, for its seeds. ``lab``: the label crop of the
    component's box. Returns what :func:`_split_seeds` returns for the component's mask.
    """
    nn = segs.size
    loc = np.full(seg_mean.size, -1, np.int64)
    for i in range(nn):
        loc[segs[i]] = i
    mean = np.empty(nn, np.float64)
    cnt = np.empty(nn, np.int64)
    for i in range(nn):
        mean[i] = seg_mean[segs[i]]
        cnt[i] = np.int64(seg_cnt[segs[i]])
    la = np.empty(ea.size, np.int64)
    lb = np.empty(ea.size, np.int64)
    for e in range(ea.size):
        la[e] = loc[ea[e]]
        lb[e] = loc[eb[e]]
    t, npart, part, size = _split_level(mean, cnt, la, lb, step, min_px)
    h, w = lab.shape
    if npart < 2:
        return np.zeros((h, w), np.int32), npart
    node = np.empty((h, w), np.int64)
    for y in range(h):
        for x in range(w):
            node[y, x] = loc[lab[y, x]]
    return _paint_seeds(node, mean, t, part, size, min_px)


def _split(m: np.ndarray, lab: np.ndarray, seg_mean: np.ndarray, step: float,
           min_px: float) -> list[np.ndarray]:
    """Split one component (``m``, bool, over the label crop ``lab``) into the objects it
    joins.

    The threshold on the segments' mean saliency is raised from the component's least
    salient segment in steps of ``step``; at the first level where two or more parts
    larger than ``min_px`` stand apart, the component is cut: every pixel of it goes to
    the nearest part (so the less salient rims and bridges are shared out, not dropped)
    and each part is split in turn. A component that never falls apart is one object.
    Returns the parts as masks of ``m``'s shape (:func:`_split_boxed` gives them cut to
    their boxes).
    """
    out = []
    for part, oy, ox in _split_boxed(m, lab, seg_mean, step, min_px):
        full = np.zeros(m.shape, bool)
        full[oy : oy + part.shape[0], ox : ox + part.shape[1]] = part
        out.append(full)
    return out


def _split_boxed(m: np.ndarray, lab: np.ndarray, seg_mean: np.ndarray, step: float,
                 min_px: float, graph: tuple | None = None
                 ) -> list[tuple[np.ndarray, int, int]]:
    """:func:`_split`, each part as ``(mask, y, x)``: its mask cut to its bounding box and
    where that box lies in ``m``. Each part is split in turn within its own box, so the
    deeper levels cost what the parts cover, not what the whole component's box does.
    ``graph``: ``(segs, seg_cnt, ea, eb)`` when ``m`` is a whole component of the
    selection, whose first level is then found on the segment graph
    (:func:`_split_seeds_graph`); the parts cut segments, so they are searched by pixels.
    """
    out, stack = [], [(m, 0, 0)]
    while stack:
        m, oy, ox = stack.pop()
        sub = lab[oy : oy + m.shape[0], ox : ox + m.shape[1]]
        if graph is not None:
            seeds, n = _split_seeds_graph(sub, graph[0], seg_mean, graph[1], graph[2],
                                          graph[3], float(step), float(min_px))
            graph = None
        else:
            seeds, n = _split_seeds(m, sub, seg_mean, float(step), float(min_px))
        if n < 2:
            out.append((m, oy, ox))
            continue
        free = (seeds == 0).view(np.uint8)
        # nearest seed pixel of every pixel; its seed id is the part the pixel joins
        _, near = cv2.distanceTransformWithLabels(free, cv2.DIST_L2, 5,
                                                  labelType=cv2.DIST_LABEL_PIXEL)
        ids = np.zeros(int(near.max()) + 1, np.int32)
        ids[near[free == 0]] = seeds[free == 0]
        grown = np.where(m, ids[near], 0)
        for r in range(1, n + 1):
            part = grown == r
            x, y, w, h = cv2.boundingRect(part.view(np.uint8))
            stack.append((part[y : y + h, x : x + w], oy + y, ox + x))
    return out


def _solidity(m: np.ndarray) -> float:
    """Pixels of ``m`` (bool) over the pixels of its convex hull."""
    hull = cv2.convexHull(cv2.findNonZero(m.view(np.uint8)))
    # a polygon through pixel centres covers area + perimeter / 2 + 1 pixels (Pick)
    hull_px = cv2.contourArea(hull) + cv2.arcLength(hull, True) / 2.0 + 1.0
    return float(m.sum()) / hull_px


def _compact(m: np.ndarray, lab: np.ndarray, radius: float, solidity: float,
             min_px: float, keep: float = 1.0) -> list[np.ndarray] | None:
    """The compact cores of a sprawling fragment, or None when it is compact.

    ``m`` (bool, over the label crop ``lab``) whose solidity is below ``solidity`` is
    opened by a disk of ``radius`` × sqrt(area) pixels: what only thin bridges or
    tendrils hold to the fragment (stretches of a textured table or wall that passed the
    threshold beside the object) falls away. Each core larger than ``min_px`` then takes
    back the whole segments it holds most of, so the outlines stay the segmentation's.
    None when the fragment is compact enough, when no core is left (nothing to
    prefer to the fragment itself), or when one core is left holding at least ``keep``
    of the pixels (the opening only trimmed the rim, which a small object needs).
    """
    if _solidity(m) >= solidity:
        return None
    r = radius * float(np.sqrt(m.sum()))
    if r < 1.0:
        return None
    mu8 = np.pad(m.view(np.uint8), 1)  # a zero frame: the crop's edge is background
    inside = cv2.distanceTransform(mu8, cv2.DIST_L2, 5)
    core = (inside > r).view(np.uint8)
    if not core.any():
        return None
    # opening = the points within r of a point deeper than r
    reach = cv2.distanceTransform(1 - core, cv2.DIST_L2, 5)
    opened = ((reach <= r) & (mu8 > 0))[1:-1, 1:-1].view(np.uint8)
    n, comp = cv2.connectedComponents(opened, connectivity=8)
    if n < 2:
        return None
    # each segment goes to the core holding most of its pixels, if that is half of them
    seg = lab[m]
    where = comp[m]
    segs, inv = np.unique(seg, return_inverse=True)
    counts = np.bincount(inv * n + where, minlength=segs.size * n).reshape(segs.size, n)
    best = counts[:, 1:].argmax(1) + 1
    won = counts[np.arange(segs.size), best] * 2 >= counts.sum(1)
    owner = np.where(won, best, 0)
    part = np.zeros(m.shape, np.int32)
    part[m] = owner[inv]
    pieces = [part == c for c in range(1, n)]
    pieces = [pc for pc in pieces if pc.sum() > min_px]
    if len(pieces) == 1 and keep < 1.0 and pieces[0].sum() >= keep * seg.size:
        return None
    return pieces or None


def _fragments_from_selection(
    image, labels, sal, keep, cfg, seg_mean=None, seg_cnt=None
) -> tuple[list[Fragment], np.ndarray]:
    """The fragments made of the kept segments (``keep``, bool per label) and the union of
    those segments, (H, W) bool. ``seg_mean``, ``seg_cnt``: the segments' mean saliency
    and pixel counts, when known."""
    h, w = labels.shape
    if not keep.any():
        return [], np.zeros((h, w), bool)
    comp, comp_of, area, ssum, box, pairs = _selection_components(labels, keep, sal,
                                                                   cfg.split > 0)
    min_px = max(1.0, cfg.min_area * h * w)
    if cfg.split <= 0:
        seg_mean = None
    elif seg_mean is None or seg_cnt is None:
        seg_cnt, seg_mean, _, _ = _segment_stats(labels, sal, keep.size)
    if seg_mean is not None:
        # each component's segments and adjacent pairs (both labels of a pair lie in one)
        pa, pb = pairs // keep.size, pairs % keep.size
        order = np.argsort(comp_of[pa], kind="stable")
        pa, pb = pa[order], pb[order]
        pair_bounds = np.searchsorted(comp_of[pa], np.arange(area.size + 1))
        segs_of = np.argsort(comp_of, kind="stable")  # label ids, ascending within one
        seg_bounds = np.searchsorted(comp_of[segs_of], np.arange(area.size + 1))
    frags: list[Fragment] = []
    for k in range(1, area.size):
        if area[k] <= min_px:
            continue
        x0, y0, x1, y1 = (int(v) for v in box[k])
        pieces = None  # (mask cut to its box, y, x within the component's box)
        lab_box = labels[y0 : y1 + 1, x0 : x1 + 1]
        sub = comp[y0 : y1 + 1, x0 : x1 + 1] == k if seg_mean is not None or (
            cfg.compact > 0) else None
        if seg_mean is not None:
            pr = slice(pair_bounds[k], pair_bounds[k + 1])
            graph = (segs_of[seg_bounds[k] : seg_bounds[k + 1]], seg_cnt, pa[pr], pb[pr])
            pieces = _split_boxed(sub, lab_box, seg_mean, cfg.split, min_px, graph)
        whole = pieces is None or len(pieces) == 1
        if cfg.compact > 0:
            done = []
            for pc, oy, ox in [(sub, 0, 0)] if whole else pieces:
                cores = _compact(pc, lab_box[oy : oy + pc.shape[0], ox : ox + pc.shape[1]],
                                 cfg.compact, cfg.compact_solidity, min_px, cfg.compact_keep)
                done.extend([(pc, oy, ox)] if cores is None else
                            [(c, oy, ox) for c in cores])
                whole = whole and cores is None
            pieces = done
        if whole:
            # the component is one object: everything is known from the component pass
            frags.append(
                Fragment(
                    mask=comp == k,
                    bbox=(x0, y0, x1 - x0 + 1, y1 - y0 + 1),
                    area=int(area[k]),
                    mean_saliency=float(ssum[k] / area[k]),
                    segments=np.flatnonzero(comp_of == k).tolist(),
                    image=image,
                )
            )
            continue
        for piece, oy, ox in pieces:
            py, px = np.nonzero(piece)
            py += oy
            px += ox
            y, x = y0 + int(py.min()), x0 + int(px.min())
            ph, pw = int(py.max() - py.min()) + 1, int(px.max() - px.min()) + 1
            mask = np.zeros((h, w), bool)
            mask[y0 + py, x0 + px] = True
            crop = mask[y : y + ph, x : x + pw]
            frags.append(
                Fragment(
                    mask=mask,
                    bbox=(x, y, pw, ph),
                    area=int(py.size),
                    mean_saliency=float(sal[y : y + ph, x : x + pw][crop].mean()),
                    segments=np.unique(labels[y : y + ph, x : x + pw][crop]).tolist(),
                    image=image,
                )
            )
    frags.sort(key=lambda f: f.mean_saliency * f.area, reverse=True)
    return frags, comp > 0


def fragments_from_map(
    image: np.ndarray, labels: np.ndarray, sal: np.ndarray, cfg: PerceptionConfig
) -> tuple[list[Fragment], np.ndarray]:
    """Eq. 11 and the component step: the fragments of an image given its segmentation
    and saliency map.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        The source image (attached to the fragments).
    labels : (H, W) int32 ndarray
        Segmentation, labels 0..n-1.
    sal : (H, W) float32 ndarray in [0, 1]
        Saliency map.
    cfg : PerceptionConfig

    Returns
    -------
    fragments : list of Fragment
        The first look's, most salient first (mean saliency times area), then those each
        further look (``cfg.rescan``) added, in the same order.
    selected : (H, W) bool ndarray
        Union of the kept segments of every look (before the area filter).
    """
    labels, sal = np.asarray(labels), np.asarray(sal)
    if labels.ndim != 2 or labels.shape != sal.shape or labels.shape != np.shape(image)[:2]:
        raise ParameterError(
            f"labels {labels.shape}, saliency {sal.shape} and image {np.shape(image)} must "
            "share one (H, W)"
        )
    if labels.dtype != np.int32 or sal.dtype != np.float32:
        raise ParameterError(
            f"labels must be int32 and saliency float32 (got {labels.dtype}, {sal.dtype})"
        )
    keep, seg_mean, cnt, others = _select(labels, sal, cfg)
    frags, selected = _fragments_from_selection(image, labels, sal, keep, cfg, seg_mean, cnt)
    if cfg.rescan:
        keep = _rescan(image, labels, sal, cfg, keep, seg_mean, cnt, others, frags)
        selected = keep[labels]
    return frags, selected


def extract(
    image: np.ndarray,
    p: float | None = 0.4,
    *,
    config: str | PerceptionConfig = "default",
    **params,
) -> Extraction:
    """Run the whole pipeline and return every intermediate result.

    Same parameters as :func:`extract_objects`; returns an :class:`Extraction`.
    """
    cfg = resolve_config(config, **params)
    img = as_rgb_image(image)
    theta, phi, lum, sat = sirgb_and_saturation(img)
    if p is None:
        from .attention import estimate_p

        p = estimate_p(img, config=cfg, channels=(theta, phi, lum))
    p = check_p(p)
    sal, m, d = saliency_from_channels(theta, phi, lum, sat, p, cfg)
    labels = segment_channels(theta, phi, lum, cfg)
    if min(img.shape[:2]) <= MIN_SIDE or float(sal.max()) < _NOTHING_STANDS_OUT:
        # Too small to hold an object of 1 % area with surround, or nothing stands out.
        return Extraction([], sal, labels, np.zeros(labels.shape, bool), m, d, p)
    frags, selected = fragments_from_map(img, labels, sal, cfg)
    return Extraction(frags, sal, labels, selected, m, d, p)


def extract_objects(
    image: np.ndarray,
    p: float | None = 0.4,
    *,
    config: str | PerceptionConfig = "default",
    **params,
) -> list[Fragment]:
    """Find every salient object in an image (thesis §3.4).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.
    p : float in (0, 1] or None, default 0.4
        Visual attention scale. None lets the learned attention-scale estimator
        (thesis §3.6) choose it per image when it is installed.
    config : str or PerceptionConfig
        Parameter set: a name of ``curiosa.CONFIGS`` ("default", "thesis", "robot",
        "robot-mbd", "tabletop") or a :class:`~curiosa.config.PerceptionConfig`.
    **params
        Overrides of single parameters (``delta``, ``t_s``, ``min_area`` ...).

    Returns
    -------
    list of Fragment
        Most salient first (by mean saliency times area; with ``rescan``, per look).
        Empty when nothing stands out (uniform, all-black or tiny images).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((240, 320, 3), 120, np.uint8)
    >>> yy, xx = np.mgrid[:240, :320]
    >>> img[(yy - 120) ** 2 + (xx - 160) ** 2 < 40 ** 2] = (230, 20, 20)
    >>> [f.bbox for f in extract_objects(img)]
    [(121, 81, 79, 79)]
    """
    return extract(image, p, config=config, **params).fragments


#: Long side of the frame the loop's perception (saliency, segmentation, extraction,
#: grouping) works at: the thesis's 320 x 240. Larger camera frames are shrunk for it and
#: the fragments cut from the full frame (:func:`extract_objects_scaled`).
PERCEPTION_SIDE = 320


def extract_objects_scaled(
    image: np.ndarray,
    p: float | None = 0.4,
    *,
    max_side: int | None = PERCEPTION_SIDE,
    config: str | PerceptionConfig = "default",
    **params,
) -> list[Fragment]:
    """:func:`extract_objects` on a copy of ``image`` shrunk to ``max_side`` pixels on its
    long side, with the fragments mapped back onto the full-resolution image.

    Saliency, segmentation and the component step are tuned at the thesis's 320 x 240
    and cost four times as much at 640 x 480, while the keypoint detectors learned from
    the fragments find more of an object in its full-resolution pixels. This runs the
    perception at ``max_side`` and cuts the fragments from the camera's frame.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB frame, any size.
    p, config, **params
        As :func:`extract_objects`.
    max_side : int or None, default 320
        Long side of the perception's working image; None, or an image no larger, runs
        :func:`extract_objects` on ``image`` itself.

    Returns
    -------
    list of Fragment
        Masks, boxes and areas in ``image``'s pixels (the mask is the working mask
        resized bilinearly and cut at one half), ``image`` attached; ``segments`` are
        labels of the working image's segmentation; most salient first.
    """
    img = as_rgb_image(image)
    h, w = img.shape[:2]
    if max_side is not None and (isinstance(max_side, bool)
                                 or not isinstance(max_side, int | np.integer)
                                 or max_side < 2 * MIN_SIDE):
        raise ParameterError(f"max_side must be an integer >= {2 * MIN_SIDE} or None, "
                             f"got {max_side!r}")
    if max_side is None or max(h, w) <= int(max_side):
        return extract_objects(img, p, config=config, **params)
    s = int(max_side) / max(h, w)
    small = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))),
                       interpolation=cv2.INTER_AREA)
    out = []
    for f in extract_objects(small, p, config=config, **params):
        m = cv2.resize(f.mask.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) >= 0.5
        if not m.any():
            continue
        ys, xs = np.nonzero(m)
        x0, y0 = int(xs.min()), int(ys.min())
        bbox = (x0, y0, int(xs.max()) - x0 + 1, int(ys.max()) - y0 + 1)
        out.append(Fragment(m, bbox, int(m.sum()), f.mean_saliency, list(f.segments), img))
    return out
