"""Several sensors (§4.5): soft sensors on fragments and co-evolution on generated scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curiosa import Fragment
from curiosa.semantics import WordError
from curiosa.semantics.sensors import (
    SCENE_WORDS,
    MultiSensorLearner,
    colour_sensor,
    evaluate_sensors,
    make_scene,
    position_sensor,
    sense,
    shape_sensor,
    size_sensor,
)


def _disc_fragment():
    img = np.zeros((100, 200, 3), np.uint8)
    yy, xx = np.mgrid[:100, :200]
    m = (yy - 50) ** 2 + (xx - 50) ** 2 <= 20**2
    img[m] = (255, 0, 0)
    ys, xs = np.nonzero(m)
    bbox = (int(xs.min()), int(ys.min()), int(np.ptp(xs) + 1), int(np.ptp(ys) + 1))
    return Fragment(mask=m, bbox=bbox, area=int(m.sum()), mean_saliency=1.0, image=img)


def test_soft_sensors_known_values():
    f = _disc_fragment()
    lab = colour_sensor(f)
    assert lab[0] == pytest.approx(53.2, abs=0.5) and lab[1] > 70  # sRGB red in CIELAB
    assert size_sensor(f)[0] == pytest.approx(15 * math.log(f.area / 20000))
    fill, aspect = shape_sensor(f)
    assert 0.72 * 80 < fill < 0.8 * 80 and aspect == pytest.approx(0)  # disc: ~pi/4
    x, y = position_sensor(f)
    assert x == pytest.approx(60 * 50.5 / 200, abs=0.5) and y == pytest.approx(30, abs=0.5)
    feats = sense([f, f])
    assert {k: v.shape for k, v in feats.items()} == {
        "colour": (2, 3), "size": (2, 1), "shape": (2, 2), "position": (2, 2)}


def test_generated_scene_truth():
    sc = make_scene(np.random.default_rng(0), n_subjects=2)
    assert len(sc.fragments) == 2 and len(sc.truth) == 2
    for frag, t in zip(sc.fragments, sc.truth, strict=True):
        assert set(t) == set(SCENE_WORDS) and frag.area > 50
    assert {t["position"] for t in sc.truth} != {None}
    assert len(sc.phrases()[0]) == 4


def test_coevolution_assigns_words_to_sensors():
    r = evaluate_sensors(20, seed=0, n_test=30)
    assert r["assignment"] == 1.0
    assert all(v >= 0.9 for v in r["per_sensor"].values()), r["per_sensor"]


def test_multisensor_errors():
    ml = MultiSensorLearner()
    with pytest.raises(WordError):
        ml.observe({"colour": [[1, 2, 3]]}, [["red"]])
    with pytest.raises(WordError):
        ml.observe([_disc_fragment()], [])
    with pytest.raises(WordError):
        ml.fit()
