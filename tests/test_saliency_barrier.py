"""The boundary-connectivity factor (minimum barrier distance in siRGB) and the final
contrast enhancement of the ``default`` saliency map."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import add_noise, disc_mask

import curiosa
from curiosa import saliency_map
from curiosa.config import resolve_config
from curiosa.saliency import _barrier_kernel, _enhance, boundary_connectivity

H, W = 240, 320


def exact_mbd(chan: np.ndarray) -> np.ndarray:
    """Exact minimum barrier distance to the border, by brute force: for every value
    interval [lo, hi] the pixels inside it that connect (4-neighbourhood) to a border
    pixel inside it have a barrier <= hi - lo."""
    h, w = chan.shape
    vals = np.unique(chan)
    best = np.full((h, w), np.inf)
    for lo, hi in itertools.combinations_with_replacement(vals, 2):
        inside = (chan >= lo) & (chan <= hi)
        reach = np.zeros((h, w), bool)
        stack = [
            (y, x)
            for y in range(h)
            for x in range(w)
            if (y in (0, h - 1) or x in (0, w - 1)) and inside[y, x]
        ]
        for y, x in stack:
            reach[y, x] = True
        while stack:
            y, x = stack.pop()
            for ny, nx in ((y - 1, x), (y + 1, x), (y, x - 1), (y, x + 1)):
                if 0 <= ny < h and 0 <= nx < w and inside[ny, nx] and not reach[ny, nx]:
                    reach[ny, nx] = True
                    stack.append((ny, nx))
        best[reach] = np.minimum(best[reach], hi - lo)
    return best


def test_barrier_of_nested_squares_is_exact():
    chan = np.full((9, 11), 10.0, np.float32)
    chan[2:7, 2:9] = 50.0  # a ring of 50 ...
    chan[4, 4:7] = 30.0  # ... around a core of 30: reached through the ring, barrier 40
    got = _barrier_kernel(chan[None], 3)
    np.testing.assert_allclose(got, exact_mbd(chan))
    assert got[0].max() == 0 and got[4, 5] == 40 and got[3, 3] == 40


def test_barrier_is_an_upper_bound_of_the_exact_distance_and_sums_channels():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 5, (8, 8)).astype(np.float32)
    b = rng.integers(0, 5, (8, 8)).astype(np.float32)
    ea = exact_mbd(a)
    ga = _barrier_kernel(a[None], 3)
    assert np.all(ga >= ea - 1e-6)
    assert np.mean(ga == ea) > 0.9  # three raster scans are nearly always exact
    both = _barrier_kernel(np.stack([a, b]), 3)
    np.testing.assert_allclose(both, ga + _barrier_kernel(b[None], 3))


def test_boundary_connectivity_fences_off_an_enclosed_object():
    img = np.full((H, W, 3), 120, np.uint8)
    inner = disc_mask(H, W, 120, 160, 40)
    img[inner] = (200, 40, 40)
    img[:, :30] = (200, 40, 40)  # same colour, but touching the border
    bc = boundary_connectivity(*curiosa.to_sirgb(img), grid=50)
    assert bc.shape == (H, W) and bc.dtype == np.float32
    assert 0.0 <= bc.min() and bc.max() <= 1.0
    assert bc[120, 160] > 0.9
    assert bc[120, 5] < 0.05 and bc[5, 160] < 0.05


def test_boundary_connectivity_of_a_flat_image_is_zero():
    img = add_noise(np.full((H, W, 3), 128, np.uint8), 0.5, seed=1)
    bc = boundary_connectivity(*curiosa.to_sirgb(img))
    assert float(bc.max()) < 0.5  # the noise floor keeps rounding noise unstretched


def test_barrier_lowers_a_region_that_touches_the_border():
    """Without the centre prior, two patches of one colour have the same global
    contrast; the barrier factor keeps the enclosed one and drops the one that runs
    into the border."""
    img = np.full((H, W, 3), 110, np.uint8)
    inside = np.zeros((H, W), bool)
    inside[90:150, 190:260] = True
    touching = np.zeros((H, W), bool)
    touching[90:150, 0:70] = True
    img[inside | touching] = (40, 60, 200)
    img = add_noise(img, 2.0, seed=5)
    off = saliency_map(img, config="default", center_prior=0.0, barrier=0.0, enhance=0.0)
    on = saliency_map(img, config="default", center_prior=0.0, enhance=0.0)
    ratio_off = off[touching].mean() / off[inside].mean()
    ratio_on = on[touching].mean() / on[inside].mean()
    assert ratio_on < 0.5 * ratio_off


def test_enhancement_flattens_the_background():
    img = np.full((H, W, 3), 128, np.uint8)
    disc = disc_mask(H, W, 120, 160, 45)
    img[disc] = (220, 200, 40)
    img = add_noise(img, 6.0, seed=2)
    plain = saliency_map(img, enhance=0.0)
    sharp = saliency_map(img)
    assert sharp.min() == 0.0 and sharp.max() == pytest.approx(1.0)
    bg = ~disc_mask(H, W, 120, 160, 60)
    assert sharp[bg].mean() < 0.5 * plain[bg].mean()
    assert sharp[disc].mean() > 0.8


def test_enhance_is_monotone_and_keeps_a_constant_map():
    ramp = np.linspace(0.0, 1.0, 200, dtype=np.float32).reshape(10, 20)
    out = _enhance(ramp, 20.0)
    assert np.all(np.diff(out.ravel()) >= 0)
    assert out.min() == 0 and out.max() == pytest.approx(1.0)
    flat = np.full((10, 20), 0.7, np.float32)
    np.testing.assert_array_equal(_enhance(flat, 20.0), flat)


@pytest.mark.parametrize("config", ["default", "thesis", "robot"])
def test_uniform_image_stays_empty(config):
    sal = saliency_map(np.full((H, W, 3), 90, np.uint8), config=config)
    assert float(sal.max()) < 1e-3


def test_only_default_uses_the_barrier_and_the_enhancement():
    d = resolve_config("default")
    assert d.barrier > 0 and d.enhance > 0
    for name in ("thesis", "robot"):
        cfg = resolve_config(name)
        assert cfg.barrier == 0 and cfg.enhance == 0
    with pytest.raises(curiosa.ParameterError):
        resolve_config("default", barrier=-1.0)
    with pytest.raises(curiosa.ParameterError):
        resolve_config("default", barrier_grid=2)
