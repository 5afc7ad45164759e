"""load_image: formats, conversions and every kind of bad file."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import curiosa
from curiosa import ImageError, load_image


@pytest.fixture
def rgb():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (20, 30, 3)).astype(np.uint8)


@pytest.mark.parametrize("suffix", [".png", ".bmp", ".ppm", ".tif"])
def test_lossless_formats_roundtrip(tmp_path, rgb, suffix):
    path = tmp_path / f"a{suffix}"
    Image.fromarray(rgb).save(path)
    out = load_image(path)
    assert out.dtype == np.uint8 and out.shape == (20, 30, 3)
    np.testing.assert_array_equal(out, rgb)


def test_jpeg(tmp_path):
    yy, xx = np.mgrid[:20, :30]
    smooth = np.dstack([xx * 8, yy * 12, 255 - xx * 8]).astype(np.uint8)
    path = tmp_path / "a.jpg"
    Image.fromarray(smooth).save(path, quality=95)
    out = load_image(path)
    assert out.shape == (20, 30, 3) and np.abs(out.astype(int) - smooth).mean() < 4


def test_greyscale_alpha_and_16bit(tmp_path, rgb):
    Image.fromarray(rgb[..., 0]).save(tmp_path / "g.png")
    g = load_image(tmp_path / "g.png")
    assert g.shape == (20, 30, 3) and np.array_equal(g[..., 0], g[..., 2])
    Image.fromarray(np.dstack([rgb, np.full((20, 30), 7, np.uint8)])).save(tmp_path / "a.png")
    np.testing.assert_array_equal(load_image(tmp_path / "a.png"), rgb)
    import cv2

    sixteen = (rgb.astype(np.uint16) * 257)[..., ::-1]  # BGR for OpenCV
    cv2.imwrite(str(tmp_path / "s.png"), sixteen)
    np.testing.assert_array_equal(load_image(tmp_path / "s.png"), rgb)
    Image.fromarray(rgb[..., 0].astype(np.uint16) * 257).save(tmp_path / "g16.png")
    np.testing.assert_array_equal(load_image(tmp_path / "g16.png")[..., 1], rgb[..., 0])


def test_missing_file(tmp_path):
    with pytest.raises(ImageError, match="no such file"):
        load_image(tmp_path / "nope.png")


def test_folder(tmp_path):
    with pytest.raises(ImageError, match="is a folder"):
        load_image(tmp_path)


def test_empty_file(tmp_path):
    (tmp_path / "e.png").write_bytes(b"")
    with pytest.raises(ImageError, match=r"e\.png.*empty"):
        load_image(tmp_path / "e.png")


def test_not_an_image(tmp_path):
    (tmp_path / "t.jpg").write_text("this is text, not a JPEG\n" * 20)
    with pytest.raises(ImageError, match=r"t\.jpg.*not an image"):
        load_image(tmp_path / "t.jpg")


@pytest.mark.parametrize("fmt,suffix", [("JPEG", ".jpg"), ("PNG", ".png")])
def test_truncated(tmp_path, fmt, suffix):
    rng = np.random.default_rng(1)
    big = rng.integers(0, 256, (200, 200, 3)).astype(np.uint8)
    full = tmp_path / f"full{suffix}"
    Image.fromarray(big).save(full, format=fmt)
    data = full.read_bytes()
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageError, match=r"cut.*(truncated|corrupt)"):
        load_image(cut)


def test_corrupt_header(tmp_path, rgb):
    path = tmp_path / "c.png"
    Image.fromarray(rgb).save(path)
    data = bytearray(path.read_bytes())
    data[20:40] = b"\x00" * 20  # damage the IHDR chunk
    path.write_bytes(bytes(data))
    with pytest.raises(ImageError, match=r"c\.png"):
        load_image(path)


def test_too_small(tmp_path):
    Image.fromarray(np.zeros((7, 40, 3), np.uint8)).save(tmp_path / "s.png")
    with pytest.raises(ImageError, match="40x7.*8x8"):
        load_image(tmp_path / "s.png")
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "ok.png")
    assert load_image(tmp_path / "ok.png").shape == (8, 8, 3)


def test_error_is_a_curiosa_error(tmp_path):
    with pytest.raises(curiosa.CuriosaError):
        load_image(tmp_path / "nope.png")


def test_real_fixture(fixtures_dir):
    img = load_image(fixtures_dir / "images" / "ecssd_0001.jpg")
    assert img.shape == (400, 267, 3) and img.dtype == np.uint8
