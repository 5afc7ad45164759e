"""The extraction's component steps run on the segment graph; these tests hold them to
the pixel-level definitions they replace (OpenCV's 8-connected labelling)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from curiosa.extraction import (
    _segment_stats,
    _selection_components,
    _split_boxed,
    _split_seeds,
    _split_seeds_graph,
)
from curiosa.segmentation import segment


def _labels(seed: int, shape=(60, 80)):
    """A real segmentation of a random blocky image (segments are 8-connected)."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (shape[0] // 6, shape[1] // 6, 3), dtype=np.uint8)
    img = cv2.resize(small, shape[::-1], interpolation=cv2.INTER_NEAREST)
    return segment(img, min_size=0.0)


def _pixel_components(mask, min_px):
    n, comp, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    return comp, [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] > min_px]


@pytest.mark.parametrize("seed", range(6))
def test_selection_components_match_opencv(seed):
    labels = _labels(seed)
    rng = np.random.default_rng(100 + seed)
    keep = rng.random(int(labels.max()) + 1) < 0.5
    sal = rng.random(labels.shape).astype(np.float32)
    comp, comp_of, area, ssum, box, _ = _selection_components(labels, keep, sal)
    n, ref, stats, _ = cv2.connectedComponentsWithStats(
        keep[labels].view(np.uint8), connectivity=8
    )
    assert area.size == n
    # the same partition, numbered the same way (raster order of the first pixel)
    np.testing.assert_array_equal(comp, ref)
    for k in range(1, n):
        assert area[k] == stats[k, cv2.CC_STAT_AREA]
        x, y, w, h = stats[k, :4]
        assert tuple(box[k]) == (x, y, x + w - 1, y + h - 1)
        assert ssum[k] == pytest.approx(float(sal[ref == k].astype(np.float64).sum()))
        assert np.flatnonzero(comp_of == k).tolist() == np.unique(labels[ref == k]).tolist()
    # the pairs of 8-adjacent kept labels, each once (the split's graph)
    _, _, _, _, _, codes = _selection_components(labels, keep, sal, True)
    nlab = keep.size
    want = set()
    h, w = labels.shape
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        a = labels[: h - dy, max(0, -dx) : w - max(0, dx)]
        b = labels[dy:, max(0, dx) : w + min(0, dx)]
        sel = (a != b) & keep[a] & keep[b]
        want |= set((np.minimum(a, b) * nlab + np.maximum(a, b))[sel].tolist())
    assert codes.tolist() == sorted(want)


def _split_seeds_reference(m, lab, seg_mean, step, min_px):
    """The pixel-level level search the graph version replaces."""
    means = seg_mean[lab]
    vals = np.unique(means[m])
    t, top = max(float(vals[0]), 1e-3), float(vals[-1])
    parts, comp, seen = [], None, -np.inf
    while t * step < top:
        t *= step
        if not ((vals > seen) & (vals <= t)).any():
            continue
        seen = t
        comp, parts = _pixel_components(m & (means > t), min_px)
        if len(parts) != 1:
            break
    seeds = np.zeros(m.shape, np.int32)
    if len(parts) < 2:
        return seeds, len(parts)
    for r, k in enumerate(parts, 1):
        seeds[comp == k] = r
    return seeds, len(parts)


@pytest.mark.parametrize("seed", range(8))
def test_split_seeds_match_the_pixel_search(seed):
    labels = _labels(seed)
    rng = np.random.default_rng(200 + seed)
    sal = rng.random(labels.shape).astype(np.float32)
    _, seg_mean, _, _ = _segment_stats(labels, sal, int(labels.max()) + 1)
    # a piece that cuts through segments, as the pieces of an earlier split do
    yy, xx = np.mgrid[: labels.shape[0], : labels.shape[1]]
    m = (yy - 30) ** 2 + (xx - 40) ** 2 < (18 + 3 * seed) ** 2
    got, n = _split_seeds(m, labels, seg_mean, 1.15, 20.0)
    want, n_ref = _split_seeds_reference(m, labels, seg_mean, 1.15, 20.0)
    assert n == n_ref or (n < 2 and n_ref < 2)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(6))
def test_split_seeds_on_the_segment_graph_match_the_pixel_search(seed):
    """A whole component (a union of whole segments): its level search on the segment
    graph finds what the search over its pixels' runs does."""
    labels = _labels(seed)
    rng = np.random.default_rng(300 + seed)
    keep = rng.random(int(labels.max()) + 1) < 0.7
    sal = rng.random(labels.shape).astype(np.float32) * (keep[labels] * 0.8 + 0.2)
    cnt, seg_mean, _, _ = _segment_stats(labels, sal, keep.size)
    # segments of uneven saliency, so that components fall apart at some level
    seg_mean = seg_mean * rng.choice([0.3, 1.0, 3.0], keep.size)
    comp, comp_of, area, _, box, codes = _selection_components(labels, keep, sal, True)
    pa, pb = codes // keep.size, codes % keep.size
    n_split = 0
    for k in range(1, area.size):
        x0, y0, x1, y1 = box[k]
        lab = labels[y0 : y1 + 1, x0 : x1 + 1]
        m = comp[y0 : y1 + 1, x0 : x1 + 1] == k
        mine = comp_of[pa] == k
        got, n = _split_seeds_graph(lab, np.flatnonzero(comp_of == k), seg_mean, cnt,
                                    pa[mine], pb[mine], 1.15, 5.0)
        want, n_ref = _split_seeds(m, lab, seg_mean, 1.15, 5.0)
        assert n == n_ref or (n < 2 and n_ref < 2)
        np.testing.assert_array_equal(got, want)
        n_split += n >= 2
        # and the whole split, graph first then pixels, as without the graph
        graph = (np.flatnonzero(comp_of == k), cnt, pa[mine], pb[mine])
        boxed = _split_boxed(m, lab, seg_mean, 1.15, 5.0, graph)
        plain = _split_boxed(m, lab, seg_mean, 1.15, 5.0)
        assert len(boxed) == len(plain)
        for (p, py, px), (q, qy, qx) in zip(boxed, plain, strict=True):
            assert (py, px) == (qy, qx) and np.array_equal(p, q)
    assert n_split >= 1  # the test saw components fall apart


def test_split_seeds_survive_a_run_per_pixel():
    """Four labels tiled 2 x 2: no pixel has an 8-neighbour of its label, so every pixel
    is a run of its own (the worst case for the run table)."""
    yy, xx = np.indices((40, 40))
    lab = ((yy % 2) * 2 + (xx % 2)).astype(np.int32)
    m = np.ones(lab.shape, bool)
    seg_mean = np.array([0.2, 0.9, 0.9, 0.2])
    seeds, n = _split_seeds(m, lab, seg_mean, 1.15, 5.0)
    want, n_ref = _split_seeds_reference(m, lab, seg_mean, 1.15, 5.0)
    assert n == n_ref
    np.testing.assert_array_equal(seeds, want)


def test_segment_stats_count_the_border_band():
    labels = np.zeros((10, 12), np.int32)
    labels[3:7, 3:9] = 1
    labels[0, 0] = 2
    cnt, mean, var, edge = _segment_stats(labels, np.ones(labels.shape, np.float32), 3, 2)
    assert cnt.tolist() == [95.0, 24.0, 1.0]
    assert edge.tolist() == [10 * 12 - 6 * 8 - 1, 0.0, 1.0]
    assert mean.tolist() == [1.0, 1.0, 1.0] and var.max() == 0.0


def test_fragments_from_map_names_mismatched_inputs():
    from curiosa.config import resolve_config
    from curiosa.errors import ParameterError
    from curiosa.extraction import fragments_from_map

    cfg = resolve_config("default")
    img = np.zeros((60, 80, 3), np.uint8)
    labels = _labels(0)
    sal = np.zeros(labels.shape, np.float32)
    assert fragments_from_map(img, labels, sal, cfg)[0] == []
    with pytest.raises(ParameterError, match="share one"):
        fragments_from_map(img, labels, sal[:, :-1], cfg)
    with pytest.raises(ParameterError, match="float32"):
        fragments_from_map(img, labels, sal.astype(np.float64), cfg)
