"""Peer methods: behaviour on generated images with known answers."""

from __future__ import annotations

import numpy as np
import pytest

import curiosa
from curiosa import peers
from curiosa.errors import ParameterError

H, W = 120, 160


def _disc_image(noise: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    yy, xx = np.mgrid[:H, :W]
    disc = (yy - 60) ** 2 + (xx - 90) ** 2 < 22**2
    img = np.full((H, W, 3), 128, np.uint8)
    img[disc] = (220, 30, 30)
    if noise:
        rng = np.random.default_rng(seed)
        img = np.clip(img + rng.normal(0.0, noise, img.shape), 0, 255).astype(np.uint8)
    return img, disc


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


@pytest.fixture(scope="module")
def disc():
    return _disc_image(noise=5.0)


@pytest.mark.parametrize("name", sorted(peers.PEERS))
def test_map_shape_dtype_range(name, disc):
    img, _ = disc
    sal = peers.PEERS[name](img)
    assert sal.shape == (H, W)
    assert sal.dtype == np.float32
    assert float(sal.min()) >= 0.0 and float(sal.max()) <= 1.0
    assert float(sal.max()) == pytest.approx(1.0)


@pytest.mark.parametrize("name", sorted(peers.PEERS))
def test_disc_is_the_most_salient_region(name, disc):
    img, mask = disc
    sal = peers.PEERS[name](img)
    inside = float(sal[mask].mean())
    outside = float(sal[~mask].mean())
    assert inside > 2.0 * outside, (inside, outside)
    # the map's peak lies on the disc (or on its rim, for edge-like maps)
    ring = np.zeros_like(mask)
    yy, xx = np.mgrid[:H, :W]
    ring[(yy - 60) ** 2 + (xx - 90) ** 2 < 27**2] = True
    y, x = np.unravel_index(int(np.argmax(sal)), sal.shape)
    assert ring[y, x]


@pytest.mark.parametrize(
    "name", ["frequency_tuned", "histogram_contrast", "region_contrast", "minimum_barrier"]
)
def test_full_resolution_maps_cut_the_disc(name, disc):
    img, mask = disc
    assert _iou(peers.adaptive_threshold(peers.PEERS[name](img)), mask) > 0.8


@pytest.mark.parametrize("name", sorted(peers.PEERS))
def test_uniform_image_gives_a_flat_map(name):
    img = np.full((64, 80, 3), 90, np.uint8)
    sal = peers.PEERS[name](img)
    assert sal.shape == (64, 80) and sal.dtype == np.float32
    assert float(sal.max() - sal.min()) < 1e-3 or float(sal.std()) < 0.2
    assert not np.any(np.isnan(sal))


def test_ft_adaptive_threshold_iou(disc):
    img, mask = disc
    assert _iou(peers.adaptive_threshold(peers.frequency_tuned(img)), mask) > 0.8


@pytest.mark.parametrize("seg", ["meanshift", "felzenszwalb", "slic", "curiosa"])
def test_ft_segment_threshold_iou(seg, disc):
    img, mask = disc
    sal = peers.frequency_tuned(img)
    out = peers.segment_threshold(img, sal, segmentation=seg)
    assert out.dtype == np.bool_ and out.shape == mask.shape
    assert _iou(out, mask) > 0.8


def test_segment_threshold_accepts_labels(disc):
    img, mask = disc
    labels = mask.astype(np.int64) * 7  # background 0, disc 7
    out = peers.segment_threshold(img, peers.frequency_tuned(img), labels)
    assert _iou(out, mask) > 0.99


def test_adaptive_threshold_rule():
    sal = np.zeros((10, 10), np.float32)
    sal[2:4, 2:4] = 1.0
    sal[6, 6] = 0.05  # below 2 x mean = 0.081
    out = peers.adaptive_threshold(sal)
    assert out.sum() == 4 and out[2, 2] and not out[6, 6]
    assert peers.adaptive_level(sal) == pytest.approx(2 * sal.mean())
    bright = np.full((10, 10), 0.9, np.float32)
    bright[0, 0] = 1.0  # 2 x mean > max: the cap keeps the peak
    assert peers.adaptive_threshold(bright).sum() == 1
    assert not peers.adaptive_threshold(np.zeros((5, 5))).any()


def test_adaptive_threshold_bad_input():
    with pytest.raises(curiosa.ImageError):
        peers.adaptive_threshold(np.zeros((4, 4, 3)))
    with pytest.raises(curiosa.ImageError):
        peers.adaptive_threshold([[0.1, 0.2]])
    with pytest.raises(curiosa.ImageError):
        peers.adaptive_threshold(np.array([[np.nan, 0.0]]))


def test_segment_threshold_bad_input(disc):
    img, _ = disc
    with pytest.raises(curiosa.ImageError):
        peers.segment_threshold(img, np.zeros((5, 5), np.float32))
    with pytest.raises(ParameterError):
        peers.segment_threshold(img, peers.frequency_tuned(img), segmentation="watershed")
    with pytest.raises(curiosa.ImageError):
        peers.segment_threshold(img, peers.frequency_tuned(img), np.zeros((3, 3), int))


def _two_colour() -> np.ndarray:
    img = np.full((H, W, 3), (40, 90, 200), np.uint8)
    img[:, W // 2 :] = (230, 200, 30)
    return img


@pytest.mark.parametrize("name", sorted(peers.SEGMENTERS))
def test_segmenters_split_two_colours(name):
    img = _two_colour()
    labels = peers.SEGMENTERS[name](img)
    assert labels.shape == (H, W) and labels.dtype == np.int32
    assert labels.min() == 0 and int(labels.max()) + 1 >= 2
    # no region straddles the colour boundary
    left = set(np.unique(labels[:, : W // 2]).tolist())
    right = set(np.unique(labels[:, W // 2 :]).tolist())
    assert not left & right


@pytest.mark.parametrize("name", ["felzenszwalb", "meanshift"])
def test_segmenters_uniform_is_one_region(name):
    labels = peers.SEGMENTERS[name](np.full((H, W, 3), 77, np.uint8))
    assert int(labels.max()) + 1 <= 2


def test_slic_uniform_gives_superpixel_grid():
    labels = peers.slic(np.full((H, W, 3), 77, np.uint8), n_segments=50)
    assert 20 <= int(labels.max()) + 1 <= 100


def test_mean_shift_filter_shape():
    img, _ = _disc_image(noise=5.0)
    out = peers.mean_shift_filter(img)
    assert out.shape == img.shape and out.dtype == np.uint8
    # filtering removes the noise
    assert float(out[:, :30].astype(float).std()) < float(img[:, :30].astype(float).std())


ALL = list(peers.PEERS.values()) + list(peers.SEGMENTERS.values()) + [peers.mean_shift_filter]


@pytest.mark.parametrize("fn", ALL, ids=lambda f: f.__name__)
def test_bad_images_raise_image_error(fn):
    for bad in (None, np.zeros((10, 10, 2), np.uint8), np.full((10, 10, 3), 2.0), "img.png"):
        with pytest.raises(curiosa.ImageError):
            fn(bad)


@pytest.mark.parametrize("fn", list(peers.PEERS.values()), ids=lambda f: f.__name__)
def test_maps_accept_grey_float_and_small_images(fn):
    grey = np.zeros((12, 16), np.float64)
    grey[4:8, 6:10] = 1.0
    sal = fn(grey)
    assert sal.shape == (12, 16) and sal.dtype == np.float32
    assert np.all((sal >= 0) & (sal <= 1))
    tiny = fn(np.zeros((8, 8, 3), np.uint8))
    assert tiny.shape == (8, 8)


def test_registry_names():
    assert set(peers.PEERS) == {
        "frequency_tuned",
        "spectral_residual",
        "fine_grained",
        "histogram_contrast",
        "region_contrast",
        "minimum_barrier",
    }
    assert set(peers.LABELS) >= set(peers.PEERS) | set(peers.SEGMENTERS)
