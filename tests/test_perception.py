"""Behaviour of the perception core on images whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import add_noise, disc_mask, iou, union_mask

import curiosa
from curiosa import extract_objects, saliency_map, segment, to_sirgb

H, W = 240, 320


def grey_scene(value: int = 128) -> np.ndarray:
    return np.full((H, W, 3), value, np.uint8)


# --- siRGB -----------------------------------------------------------------------------


def test_sirgb_ranges_and_known_colours():
    img = np.array(
        [[[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255], [0, 0, 0], [10, 10, 10]]],
        np.uint8,
    )
    theta, phi, lum = to_sirgb(np.repeat(img, 8, axis=0))
    for ch in (theta, phi, lum):
        assert ch.dtype == np.float32 and ch.min() >= 0 and ch.max() <= 255
    t, p, lv = theta[0], phi[0], lum[0]
    assert t[0] == pytest.approx(255, abs=0.1) and p[0] == pytest.approx(0, abs=0.1)  # red
    assert t[1] == pytest.approx(255, abs=0.1) and p[1] == pytest.approx(255, abs=0.1)  # green
    assert t[2] == pytest.approx(0, abs=0.1)  # blue: on the zenith
    assert lv[3] == pytest.approx(255, abs=0.1)  # white is 255
    # black has the grey axis' chromaticity; dark grey the same chromaticity as white
    assert (t[4], p[4]) == pytest.approx((t[3], p[3]), abs=0.1)
    assert (t[5], p[5]) == pytest.approx((t[3], p[3]), abs=0.1)


def test_sirgb_chromaticity_invariant_to_intensity():
    rng = np.random.default_rng(1)
    base = rng.integers(60, 120, (16, 16, 3)).astype(np.uint8)
    t1, p1, l1 = to_sirgb(base)
    t2, p2, l2 = to_sirgb(base * 2)
    np.testing.assert_allclose(t1, t2, atol=0.01)
    np.testing.assert_allclose(p1, p2, atol=0.01)
    np.testing.assert_allclose(l2, 2 * l1, rtol=1e-4)


def test_sirgb_matches_the_formulas_and_takes_views():
    """The fast kernel against numpy's arctan2 (its polynomial is within 1e-5 rad) on
    random pixels, and a strided view gives what its copy gives."""
    from curiosa.color import sirgb_and_saturation

    rng = np.random.default_rng(7)
    img = rng.integers(1, 256, (30, 41, 3)).astype(np.uint8)
    theta, phi, lum, sat = sirgb_and_saturation(img)
    rgb = img.astype(np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    scale = 255.0 / (np.pi / 2)
    np.testing.assert_allclose(theta, np.arctan2(np.hypot(r, g), b) * scale, atol=2e-3)
    np.testing.assert_allclose(phi, np.arctan2(g, r) * scale, atol=2e-3)
    np.testing.assert_allclose(lum, np.sqrt(r * r + g * g + b * b) / np.sqrt(3), rtol=1e-6)
    np.testing.assert_allclose(sat, (rgb.max(-1) - rgb.min(-1)) / 255.0, atol=1e-7)
    view = img[::-2, 1::2]
    for a, c in zip(sirgb_and_saturation(view), sirgb_and_saturation(view.copy()), strict=True):
        np.testing.assert_array_equal(a, c)


# --- saliency ----------------------------------------------------------------------------


def test_saliency_map_shape_range_and_object_is_salient():
    img = grey_scene()
    disc = disc_mask(H, W, 120, 160, 35)
    img[disc] = (230, 30, 30)
    for config in ("default", "thesis"):
        sal = saliency_map(img, config=config)
        assert sal.shape == (H, W) and sal.dtype == np.float32
        assert 0.0 <= sal.min() and sal.max() <= 1.0
        assert sal[disc].mean() > 2 * sal[~disc].mean()


def test_saliency_of_uniform_image_is_zero_and_safe():
    for config in ("default", "thesis"):
        sal = saliency_map(grey_scene(), config=config)
        assert float(sal.max()) < 1e-3


def test_center_surround_is_integral_histogram_exact():
    """The block integral histogram at stride 1 equals brute force Eq. 4–5."""
    from curiosa.color import sirgb_and_saturation
    from curiosa.saliency import _center_surround_kernel

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (20, 26, 3)).astype(np.uint8)
    th, ph, lu, sa = sirgb_and_saturation(img)
    bins, rc, rq = 8, 3, 5
    got = _center_surround_kernel(th, ph, lu, sa, bins, 1, rc, rq, False)
    chans = [np.minimum((c * bins / 256).astype(int), bins - 1) for c in (lu, ph, th)]
    for y, x in [(0, 0), (10, 13), (19, 25), (5, 20)]:
        c = np.zeros(lu.shape, bool)
        c[max(0, y - rc) : y + rc + 1, max(0, x - rc) : x + rc + 1] = True
        q = np.zeros(lu.shape, bool)
        q[max(0, y - rq) : y + rq + 1, max(0, x - rq) : x + rq + 1] = True
        ring = q & ~c
        d = [
            np.abs(
                np.bincount(ch[c], minlength=bins) / c.sum()
                - np.bincount(ch[ring], minlength=bins) / ring.sum()
            ).sum()
            for ch in chans
        ]
        s = 1 / (1 + np.exp(-10 * (sa[c].mean() - 0.5)))
        assert got[y, x] == pytest.approx(s * max(d[1], d[2]) + (1 - s) * d[0], abs=1e-5)


def test_larger_p_favours_larger_structure():
    """A dull square holding four small vivid discs: relative to the discs, the square's
    plain interior gains centre-surround saliency as p grows (thesis Fig. 16)."""
    img = grey_scene(90)
    square = np.zeros((H, W), bool)
    square[50:190, 90:230] = True
    img[square] = (120, 110, 95)
    discs = np.zeros((H, W), bool)
    for cy in (90, 150):
        for cx in (130, 190):
            discs |= disc_mask(H, W, cy, cx, 18)
    img[discs] = (250, 240, 20)
    plain = square & ~discs

    def plain_over_discs(p):
        d = curiosa.center_surround(img, p)
        return d[plain].mean() / d[discs].mean()

    small, large = plain_over_discs(0.05), plain_over_discs(0.8)
    assert large > 1.4 * small
    assert small < 0.8  # at a small scale the discs stand out from the square


# --- segmentation -------------------------------------------------------------------------


def test_segment_two_halves_and_labels():
    img = grey_scene()
    img[:, W // 2 :] = (200, 40, 40)
    for config in ("default", "thesis"):
        lab = segment(img, config=config)
        assert lab.dtype == np.int32 and lab.shape == (H, W)
        assert lab.max() + 1 == 2 and lab.min() == 0
        assert len(np.unique(lab[:, : W // 2])) == 1


def test_segment_regions_are_connected():
    """Pixels join 4-neighbours; Algorithm 3 may merge the left and upper neighbours'
    regions, which touch diagonally, so regions are 8-connected."""
    from scipy import ndimage

    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (40, 50, 3)).astype(np.uint8)
    img = np.repeat(np.repeat(img, 3, axis=0), 3, axis=1)
    lab = segment(img)
    for k in np.unique(lab)[:50]:
        _, n = ndimage.label(lab == k, structure=np.ones((3, 3)))
        assert n == 1


def test_grey_object_on_grey_wall_is_its_own_region():
    """Two greys 40 levels apart (a stone statue on a stone wall): with the thesis's
    alpha, which looks at intensity only, mid-grey pixels are compared by their
    chromaticity, which is noise near the grey axis, and the two merge; ``grey_chroma``
    lets intensity decide there."""
    img = np.full((H, W, 3), 110, np.uint8)
    img[60:180, 100:220] = 150
    img = add_noise(img, 1.5)
    inside = (slice(70, 170), slice(110, 210))
    outside = (slice(0, 50), slice(0, W))
    lab = segment(img)
    assert set(np.unique(lab[inside])).isdisjoint(np.unique(lab[outside]))
    lab_thesis_alpha = segment(img, grey_chroma=0.0)
    assert set(np.unique(lab_thesis_alpha[inside])) & set(np.unique(lab_thesis_alpha[outside]))


def test_hard_shadow_does_not_split_the_floor():
    """A floor with a hard cast shadow (RGB halved) stays one region: chromaticity does
    not change under a shadow."""
    floor = np.array([180, 130, 70], np.float32)
    img = np.empty((H, W, 3), np.float32)
    img[:] = floor
    yy, xx = np.mgrid[:H, :W]
    shadow = (xx > 0.8 * yy + 60) & (xx < 0.8 * yy + 180)
    img[shadow] = floor * 0.5
    img = add_noise(img.astype(np.uint8), 2.0)
    lab = segment(img)
    values, counts = np.unique(lab, return_counts=True)
    assert counts.max() > 0.97 * H * W  # one region holds (almost) the whole floor
    assert extract_objects(img) == []  # and nothing on it is salient


def test_specular_highlight_does_not_split_a_ball():
    img = grey_scene(110)
    ball = disc_mask(H, W, 120, 160, 45)
    img[ball] = (200, 30, 30)
    yy, xx = np.mgrid[:H, :W]
    r2 = (yy - 105.0) ** 2 + (xx - 145.0) ** 2
    glint = ball & (r2 < 14**2)
    # a highlight: the red brightens and desaturates toward the white of the light
    mix = np.clip(1.0 - r2 / 14**2, 0, 1)[..., None] * 0.6
    img = np.where(glint[..., None], img * (1 - mix) + 255 * mix, img).astype(np.uint8)
    frags = extract_objects(add_noise(img, 2.0))
    assert len(frags) == 1
    assert iou(frags[0].mask, ball) >= 0.9


# --- extraction ---------------------------------------------------------------------------


def test_saturated_disc_on_grey_is_extracted():
    img = grey_scene()
    disc = disc_mask(H, W, 120, 160, 40)
    img[disc] = (230, 20, 20)
    frags = extract_objects(add_noise(img, 3.0))
    assert len(frags) == 1
    f = frags[0]
    assert iou(f.mask, disc) >= 0.9
    x, y, w, h = f.bbox
    assert abs(x - 120) <= 3 and abs(y - 80) <= 3 and abs(w - 80) <= 4 and abs(h - 80) <= 4
    assert f.area == int(f.mask.sum())
    assert 0 < f.mean_saliency <= 1
    crop = f.crop()
    assert crop.shape == (h, w, 3) and crop.dtype == np.uint8
    assert np.all(crop[~f.crop_mask()] == 0)
    assert np.array_equal(f.crop(masked=False), f.image[y : y + h, x : x + w])
    assert f.image.shape == img.shape


def test_two_separate_objects_give_two_fragments():
    img = grey_scene(120)
    a = disc_mask(H, W, 110, 100, 28)
    b = disc_mask(H, W, 130, 225, 28)
    img[a] = (30, 60, 220)
    img[b] = (240, 200, 20)
    frags = extract_objects(add_noise(img, 3.0))
    assert len(frags) == 2
    masks = sorted((f.mask for f in frags), key=lambda m: np.argwhere(m)[:, 1].mean())
    assert iou(masks[0], a) > 0.85 and iou(masks[1], b) > 0.85


@pytest.mark.parametrize(
    "background,obj",
    [
        ((200, 60, 40), (235, 235, 235)),
        ((40, 140, 60), (30, 30, 30)),
        ((128, 128, 128), (40, 90, 230)),
    ],
    ids=["white-on-red", "black-on-green", "blue-on-grey"],
)
def test_achromatic_and_chromatic_objects_are_found(background, obj):
    img = np.empty((H, W, 3), np.uint8)
    img[:] = background
    disc = disc_mask(H, W, 120, 160, 38)
    img[disc] = obj
    frags = extract_objects(add_noise(img, 3.0))
    assert len(frags) >= 1
    assert iou(union_mask(frags, (H, W)), disc) > 0.85


@pytest.mark.parametrize("config", ["default", "thesis"])
@pytest.mark.parametrize(
    "image",
    [
        np.full((240, 320, 3), 77, np.uint8),
        np.zeros((240, 320, 3), np.uint8),
        np.full((8, 8, 3), 200, np.uint8),
        np.random.default_rng(0).integers(0, 256, (8, 8, 3)).astype(np.uint8),
    ],
    ids=["uniform", "black", "8x8", "8x8-noise"],
)
def test_degenerate_images_give_no_object_and_no_error(image, config):
    assert extract_objects(image, config=config) == []


def test_input_conversions_and_errors():
    img = grey_scene()
    img[100:140, 140:180] = (230, 20, 20)
    ref = extract_objects(img)
    assert len(extract_objects(img.astype(np.float32) / 255.0)) == len(ref)
    rgba = np.dstack([img, np.full((H, W), 255, np.uint8)])
    assert len(extract_objects(rgba)) == len(ref)
    with pytest.raises(curiosa.ImageError, match="shape"):
        extract_objects(np.zeros((10, 10, 5), np.uint8))
    with pytest.raises(curiosa.ImageError, match="numpy array"):
        extract_objects([[1, 2, 3]])
    with pytest.raises(curiosa.ImageError, match="float"):
        saliency_map(np.full((10, 10, 3), 3.0))
    with pytest.raises(curiosa.ParameterError, match="p must be"):
        extract_objects(img, p=1.5)
    with pytest.raises(curiosa.ParameterError, match="unknown parameter"):
        extract_objects(img, deltaa=3)
    with pytest.raises(curiosa.ParameterError, match="unknown configuration"):
        segment(img, config="fast")


def test_configs_are_deterministic():
    rng = np.random.default_rng(2)
    img = add_noise(grey_scene(), 20.0, seed=4)
    img[60:160, 100:220] = rng.integers(150, 255, 3)
    a = curiosa.extract(img)
    b = curiosa.extract(img.copy())
    assert np.array_equal(a.labels, b.labels)
    assert np.array_equal(a.saliency, b.saliency)


def test_robot_config_finds_objects_away_from_the_centre():
    """The default's centre prior favours centred objects; the robot preset, for a camera
    whose objects may be anywhere, finds one near a corner."""
    img = grey_scene(120)
    corner = disc_mask(H, W, 45, 55, 30)
    img[corner] = (40, 170, 60)
    frags = extract_objects(add_noise(img, 3.0), config="robot")
    assert len(frags) == 1 and iou(frags[0].mask, corner) > 0.85
    assert curiosa.CONFIGS["robot"].center_prior == 0
