"""What the COIL tags, images and features allow (issue 5): pixel colour windows,
resubstitution and the thesis's wording of the split (images in halves)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from curiosa import load_image
from curiosa.errors import DatasetError, ImageError, ParameterError
from curiosa.semantics.baselines import CentroidBaseline, MixtureBaseline
from curiosa.semantics.coil import object_features, object_mask, pixel_features, pixel_word_shares
from curiosa.semantics.experiments import (
    CoilData,
    resubstitution,
    tag_visibility,
    view_split,
)

COIL = Path(__file__).parent / "fixtures" / "coil"
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
needs_coil = pytest.mark.skipif(not (SHARED / "coil100" / "tags-train.csv").is_file(),
                                reason="needs ../shared/data/coil100")


def _object_on_turntable() -> np.ndarray:
    img = np.full((64, 64, 3), 8, np.uint8)  # the dark turntable
    img[16:48, 16:48] = (215, 30, 30)  # a red box, 1024 pixels
    img[16:24, 16:48] = (245, 245, 245)  # its white lid, 256 of them
    return img


def test_pixel_shares_of_a_drawn_object():
    img = _object_on_turntable()
    m = object_mask(img)
    assert m.sum() == 32 * 32  # the turntable is not part of the object
    sh = pixel_word_shares(img)
    assert sh["red"] == pytest.approx(0.75)
    assert sh["white"] == pytest.approx(0.25)
    assert sh["black"] == sh["blue"] == sh["green"] == 0.0
    # a mask given by the caller replaces the background rule
    only_lid = np.zeros((64, 64), bool)
    only_lid[16:24, 16:48] = True
    assert pixel_word_shares(img, ("white", "red"), mask=only_lid) == {"white": 1.0,
                                                                      "red": 0.0}


def test_pixel_shares_on_real_views():
    red = pixel_word_shares(load_image(COIL / "obj93__0.png"))
    assert red["red"] > 0.5 and red["blue"] == 0.0
    # obj54 is tagged "blue yellow", but its blue print reads dark green in the image
    advil = pixel_word_shares(load_image(COIL / "obj54__0.png"))
    assert advil["yellow"] > 0.5 and advil["blue"] < 0.01 and advil["green"] > 0.1
    # obj79 is tagged "black yellow"; its thin black print is blended with the yellow
    anacin = pixel_word_shares(load_image(COIL / "obj79__0.png"))
    assert anacin["yellow"] > 0.8 and anacin["black"] < 0.05


def test_pixel_shares_bad_input():
    with pytest.raises(ImageError, match="shape"):
        pixel_word_shares(np.zeros((4, 4, 2), np.uint8))
    with pytest.raises(ParameterError, match="mask"):
        pixel_word_shares(_object_on_turntable(), mask=np.ones((8, 8), bool))
    with pytest.raises(ValueError, match="purple"):
        pixel_word_shares(_object_on_turntable(), ("red", "purple"))
    # an image with nothing but turntable: no object, every share 0
    assert set(pixel_word_shares(np.full((32, 32, 3), 8, np.uint8)).values()) == {0.0}


def test_pixel_features_keep_what_segment_means_blur():
    x, w = pixel_features(79, views=(0,), coil_dir=COIL)
    assert x.shape == (len(w), 3) and abs(w.sum() - 1) < 1e-9
    xs, ws = object_features(79, views=(0,), coil_dir=COIL)
    # finer than the segments: more colours, the yellow still the largest by far
    assert len(w) > len(ws)
    assert x[np.argmax(w), 2] > 40 and xs[np.argmax(ws), 2] > 40  # b*: yellow
    with pytest.raises(DatasetError, match="missing COIL image"):
        pixel_features(79, views=(0, 30), coil_dir=COIL)


@needs_coil
def test_resubstitution_and_visibility_on_coil():
    data = CoilData.load(SHARED / "coil100")
    r = resubstitution(MixtureBaseline, data, "colour")
    wrong = {e[0] for e in r["errors"]}
    assert r["exact"] == pytest.approx(1 - len(wrong) / len(data.objects))
    # learned on itself, obj54 is still "yellow" only: no feature carries its blue
    assert 54 in wrong and 0.5 < r["exact"] < 1.0
    # a weaker model expresses less of the same tags
    assert resubstitution(CentroidBaseline, data, "colour")["exact"] < r["exact"]
    vis = tag_visibility([54, 90], coil_dir=SHARED / "coil100")
    assert vis[54]["blue"] < 0.01 < vis[90]["red"]


@needs_coil
def test_view_split_protocols():
    obj = view_split(MixtureBaseline, "colour", "object", repeats=1,
                     coil_dir=SHARED / "coil100")
    img = view_split(MixtureBaseline, "colour", "image", repeats=1,
                     coil_dir=SHARED / "coil100")
    assert obj["tests"] == 38  # every object has views on both sides of the split
    assert img["tests"] == 38 * 12 // 2
    assert 0.5 < obj["exact"] < 1.0 and 0.4 < img["exact"] < 1.0
    with pytest.raises(ParameterError, match="unit"):
        view_split(MixtureBaseline, unit="scene")
    with pytest.raises(ParameterError, match="repeats"):
        view_split(MixtureBaseline, repeats=0)
