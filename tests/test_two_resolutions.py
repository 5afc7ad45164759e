"""Perception at 320 x 240, detectors at the camera's full frame (issue 4)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from objects_support import background, view

import curiosa
from curiosa.errors import ParameterError
from curiosa.objects_bench import check_frame, run_objects_bench
from curiosa.scenes import mask_iou


def _scene_640():
    """A SOD photograph at 640 x 480 with a COIL object pasted at full resolution."""
    img, _ = background(0)
    img = cv2.resize(img, (640, 480), interpolation=cv2.INTER_LINEAR)
    crop, mask = view(19, 0)
    side = 200
    h, w = mask.shape
    s = side / max(h, w)
    size = (round(w * s), round(h * s))
    c = cv2.resize(crop, size, interpolation=cv2.INTER_LINEAR)
    m = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    full = np.zeros((480, 640), bool)
    x, y = 250, 60
    img[y : y + size[1], x : x + size[0]][m] = c[m]
    full[y : y + size[1], x : x + size[0]] = m
    return img, full


def test_scaled_extraction_returns_full_resolution_fragments_of_the_small_extraction():
    img, truth = _scene_640()
    small = cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA)
    ref = curiosa.extract_objects(small, 0.4, config="robot-mbd")
    got = curiosa.extract_objects_scaled(img, 0.4, config="robot-mbd", max_side=320)
    assert len(got) == len(ref) > 0
    for f, r in zip(got, ref, strict=True):
        assert f.mask.shape == (480, 640) and f.image is not None and f.image.shape == img.shape
        x, y, w, h = f.bbox
        ys, xs = np.nonzero(f.mask)
        assert (x, y, w, h) == (xs.min(), ys.min(), xs.max() - xs.min() + 1,
                                ys.max() - ys.min() + 1)
        assert f.area == int(f.mask.sum())
        # the same object as the small fragment, twice as large on each side
        up = cv2.resize(r.mask.astype(np.uint8), (640, 480), interpolation=cv2.INTER_NEAREST)
        assert mask_iou(f.mask, up > 0) > 0.9
        assert 3.5 < f.area / r.area < 4.5
        assert f.crop().shape[:2] == (h, w)
    # the pasted object is found, at full resolution
    assert max(mask_iou(f.mask, truth) for f in got) > 0.5


def test_scaled_extraction_leaves_small_frames_alone_and_checks_max_side():
    img, _ = background(0)
    a = curiosa.extract_objects(img, 0.4, config="robot-mbd")
    b = curiosa.extract_objects_scaled(img, 0.4, config="robot-mbd", max_side=320)
    assert [f.bbox for f in a] == [f.bbox for f in b]
    for bad in (0, 10, True, "abc", 320.0):
        with pytest.raises(ParameterError, match="max_side"):
            curiosa.extract_objects_scaled(img, max_side=bad)


def test_learner_learns_from_full_frames_and_checks_perception_side(tmp_path):
    from curiosa.learning import ObjectLearner
    from curiosa.memory import Memory

    img, _ = _scene_640()
    with Memory(tmp_path / "m.sqlite") as mem:
        with pytest.raises(ParameterError, match="perception_side"):
            ObjectLearner(mem, perception_side=4)
        learner = ObjectLearner(mem, min_members=1, perception_side=320)
        r = learner.step(img, "frame0")
        assert r.n_fragments > 0
        crop, _ = mem.fragment_images(r.group_ids[0])[0]
        # the stored fragment is cut from the 640 x 480 frame
        big = curiosa.extract_objects_scaled(img, 0.4, config="robot-mbd", max_side=320)[0]
        assert crop.shape[:2] == big.bbox[3:1:-1]


def test_frame_sizes_are_checked_before_any_work(tmp_path):
    assert check_frame("640x480") == (640, 480)
    assert check_frame((320, 240)) == (320, 240)
    for bad in ("640x360", "big", (100, 75), "320x240x3"):
        with pytest.raises(ParameterError, match="frame"):
            check_frame(bad)
    with pytest.raises(ParameterError, match="COIL"):
        run_objects_bench(tmp_path, [tmp_path], frame=(640, 480), out=tmp_path)


def test_learn_objects_cli_with_a_640_by_480_simulated_camera(tmp_path):
    """`learn-objects --sim 1 --sim-frame 640x480`: fragments are cut from the 640 x 480
    frames (perception at 320 x 240); bad sizes are refused before the memory changes."""
    import subprocess
    import sys
    from pathlib import Path

    from curiosa.memory import Memory

    photos = Path(__file__).parent / "fixtures" / "saliency_mini" / "images"
    mem = tmp_path / "sim.mem"
    args = [sys.executable, "-m", "curiosa", "learn-objects", "--sim", "1", "--sim-photos",
            str(photos), "--memory", str(mem), "--min-members", "3", "-q"]
    p = subprocess.run([*args, "--sim-frame", "640x480", "--max-frames", "6"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    with Memory(mem) as m:
        rows = m.fragment_rows()
        assert rows and m.n_steps == 6
        # boxes in 640 x 480 pixels: at least one fragment reaches past 320 x 240's frame
        assert max(r["bbox"][0] + r["bbox"][2] for r in rows) > 320 or max(
            r["bbox"][1] + r["bbox"][3] for r in rows) > 240
    for bad, what in ((["--sim-frame", "640x360"], "frame"),
                      (["--perception-side", "5"], "perception-side")):
        p = subprocess.run([*args, *bad], capture_output=True, text=True, timeout=300)
        assert p.returncode != 0 and what in p.stderr and "Traceback" not in p.stderr
    with Memory(mem) as m:
        assert m.n_steps == 6  # nothing lost
