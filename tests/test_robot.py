"""The body interface and the simulated world (pybullet's TinyRenderer, rendered for real)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from curiosa.errors import CuriosaError, DatasetError, ParameterError
from curiosa.grouping import FragmentGrouper
from curiosa.robot import (
    Body,
    BodyError,
    Context,
    HeadMove,
    ObjectSpec,
    SimulatedWorld,
    Webcam,
    object_catalogue,
)
from curiosa.robot.sim import KINDS

FIXTURES = Path(__file__).parent / "fixtures"
PHOTOS = sorted(str(p) for p in FIXTURES.rglob("*.jpg"))
BOX = ObjectSpec("box", "box", (0.09, 0.06, 0.12), texture=PHOTOS[0])


@pytest.fixture
def world():
    with SimulatedWorld(seed=3) as w:
        w.set_context(Context(walls=tuple(PHOTOS[1:4]), table_color=(0.7, 0.7, 0.7)))
        yield w


def _centroid(mask: np.ndarray) -> tuple[float, float]:
    ys, xs = np.nonzero(mask)
    return float(xs.mean()), float(ys.mean())


def test_frame_and_truth(world):
    label = world.place(BOX, 0.0, 0.1, yaw=0.4)
    world.look_at((0.0, 0.1), distance=0.35, azimuth=0.3, height=0.25)
    obs = world.observe()
    assert obs.image.shape == (240, 320, 3) and obs.image.dtype == np.uint8
    labels = obs.truth["labels"]
    assert labels.shape == (240, 320) and obs.truth["names"] == {label: "box"}
    m = labels == label
    assert 1500 < m.sum() < 30000  # a 9 x 12 cm box 35 cm away fills part of the frame
    cx, cy = _centroid(m)  # looked at: near the middle of the frame
    assert 100 < cx < 220 and 60 < cy < 200
    # the truth is the object's pixels: they differ from the table around them
    ring = cv2.dilate(m.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
    ring &= labels == 0
    assert np.abs(obs.image[m].mean(0) - obs.image[ring].mean(0)).max() > 10


def test_same_seed_same_frames():
    frames = []
    for seed in (5, 5, 6):
        with SimulatedWorld(seed=seed) as w:
            w.set_context(Context(walls=(PHOTOS[2],)))
            w.place(BOX, 0.05, 0.1)
            w.look_at((0.05, 0.1), 0.4, -0.2, 0.3)
            frames.append(w.observe().image)
    assert np.array_equal(frames[0], frames[1])
    assert not np.array_equal(frames[0], frames[2])  # other sensor noise


def test_head_move_turns_the_view(world):
    world.place(BOX, 0.0, 0.1)
    world.look_at((0.0, 0.1), 0.4, 0.0, 0.3)
    x0, y0 = _centroid(world.observe().truth["labels"] == 1)
    obs = world.act(HeadMove(pan=0.15))  # turn left: the world moves right in the image
    x1, _ = _centroid(obs.truth["labels"] == 1)
    assert x1 > x0 + 20
    obs = world.act(HeadMove(pan=-0.15, tilt=0.1))  # back, and look further down
    x2, y2 = _centroid(obs.truth["labels"] == 1)
    assert abs(x2 - x0) < 3 and y2 < y0 - 10
    assert obs.time > 0


def test_occlusion_is_in_the_truth(world):
    small = ObjectSpec("can", "cylinder", (0.06, 0.06, 0.08), color=(0.9, 0.1, 0.1))
    world.place(small, 0.0, 0.25)
    world.look_at((0.0, 0.2), 0.4, 0.0, 0.25)
    alone = (world.observe().truth["labels"] == 1).sum()
    world.place(BOX, 0.0, 0.12)  # between the camera and the can
    seen = world.observe().truth["labels"]
    assert (seen == 2).sum() > 1000
    assert (seen == 1).sum() < 0.5 * alone
    world.remove(2)
    assert (world.observe().truth["labels"] == 1).sum() == alone


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_stands_on_the_table(world, kind):
    spec = ObjectSpec(kind, kind, (0.1, 0.1, 0.1), color=(0.2, 0.4, 0.9))
    world.place(spec, 0.0, 0.1)
    world.look_at((0.0, 0.1), 0.35, 0.0, 0.02)  # eye near the table: see its foot
    m = world.observe().truth["labels"] == 1
    assert m.sum() > 800
    # seen from 2 cm above the table top, an object standing on it reaches the horizon
    # line (the image's middle row) from above and does not float over it
    ys = np.nonzero(m)[0]
    assert ys.min() < 110 and ys.max() >= 118


def test_catalogue_is_varied_and_seeded():
    a = object_catalogue(12, PHOTOS, seed=1)
    assert a == object_catalogue(12, PHOTOS, seed=1)
    assert len({s.name for s in a}) == 12 and {s.kind for s in a} >= set(KINDS)
    textured = [s.texture for s in a if s.texture is not None]
    assert textured and len(set(textured)) == len(textured)  # each photograph once
    assert any(s.texture is None and s.kind in ("box", "cylinder", "ball") for s in a)
    with pytest.raises(DatasetError, match="too few"):
        object_catalogue(30, PHOTOS[:2], seed=0)


def test_errors_name_the_problem(world, tmp_path):
    with pytest.raises(ParameterError, match="kind 'pyramid'"):
        ObjectSpec("x", "pyramid", (0.1, 0.1, 0.1))
    with pytest.raises(ParameterError, match="size"):
        ObjectSpec("x", "box", (0.1, 0.0, 0.1))
    with pytest.raises(DatasetError, match="no such wall photograph"):
        world.set_context(Context(walls=(str(tmp_path / "none.jpg"),)))
    with pytest.raises(ParameterError, match="HeadMove"):
        world.act("left")
    with pytest.raises(ParameterError, match="no object with label 7"):
        world.remove(7)
    with pytest.raises(ParameterError, match="fov"):
        SimulatedWorld(fov=200)
    world.close()
    with pytest.raises(BodyError, match="closed"):
        world.observe()
    with pytest.raises(BodyError, match="cannot be opened"):
        Webcam(str(tmp_path / "no_such_video.avi"))
    assert issubclass(BodyError, CuriosaError)


def _video(path: Path, n: int = 3) -> None:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    assert vw.isOpened()
    for k in range(n):
        f = np.zeros((48, 64, 3), np.uint8)
        f[:, :, 2] = 200  # red in BGR
        f[10:20, 10 + 10 * k : 20 + 10 * k] = 255
        vw.write(f)
    vw.release()


def _look_around(body: Body, steps: int) -> list[np.ndarray]:
    """Behaviour code: it knows only the Body interface."""
    frames = [body.reset(seed=0).image]
    for _ in range(steps):
        frames.append(body.act(HeadMove()).image)
    return frames


def test_one_behaviour_drives_the_simulator_and_a_camera(tmp_path):
    _video(tmp_path / "v.avi", n=3)
    with Webcam(str(tmp_path / "v.avi")) as cam:
        frames = _look_around(cam, 2)
        assert len(frames) == 3 and frames[0].shape == (48, 64, 3)
        assert frames[0][30, 40, 0] > 150 and frames[0][30, 40, 2] < 80  # RGB order
        with pytest.raises(BodyError, match="no motors"):
            cam.act(HeadMove(pan=0.1))
        with pytest.raises(BodyError, match="no frame"):
            cam.observe()  # the stream is over
    with SimulatedWorld() as w:
        frames = _look_around(w, 2)
        assert len(frames) == 3 and frames[0].shape == (240, 320, 3)


def test_sim_bench_end_to_end(tmp_path, monkeypatch):
    """`bench objects --world sim` on a tiny setting: frames rendered, then the whole
    pipeline (extraction, grouping, SIFT detectors) and its report."""
    from curiosa import objects_bench
    from curiosa.objects_bench import run_objects_bench

    monkeypatch.setattr(objects_bench, "CASCADE_STAGE_POINTS", (2,))  # cascades of 3 here

    r = run_objects_bench(coil=None, backgrounds=[FIXTURES / "saliency_mini"], n_objects=2,
                          seed=0, out=tmp_path, n_negatives=4, methods=("sift",),
                          progress=False, world="sim", cascades=True,
                          cascade_params={"n_positives": 80, "n_stages": 3})
    for f in ("objects-sim.md", "objects-sim.json", "objects-sim_gallery.png"):
        assert (tmp_path / f).stat().st_size > 0
    saved = json.loads((tmp_path / "objects-sim.json").read_text())
    assert saved["protocol"]["world"] == "sim" and "frame_budget" not in saved
    assert saved["protocol"]["learning_scenes"] == 36 and saved["protocol"]["test_scenes"] == 22
    # the simulator's configuration (tabletop) and its grouping (the thesis's), recorded
    assert saved["protocol"]["config"] == "tabletop"
    thesis = {k: v for k, v in FragmentGrouper().get_params().items() if k != "keep_pixels"}
    assert saved["protocol"]["grouping"] == thesis
    assert "grouping t_area = 10, t_aspect = 0.3, t_chroma = 0.35, t_uniformity = 0.02" in (
        tmp_path / "objects-sim.md").read_text()
    full, oracle = r["full"], r["oracle_extraction"]
    assert full["extraction_iou50_pct"] >= 50  # a table scene is easier than a collage
    # wall and CPU time per frame (the CPU's is the machine's load aside)
    assert 0 < full["cpu_ms_per_frame_extract_and_group"] < 10 * full[
        "ms_per_frame_extract_and_group"]
    assert "| CPU ms per frame, extraction + grouping | – |" in (
        tmp_path / "objects-sim.md").read_text()
    assert oracle["grouping"]["right_group_pct"] >= 90
    assert oracle["grouping"]["objects_with_detector_group"] >= 1
    assert "--world sim" in (tmp_path / "objects-sim.md").read_text()
    # the cascades of the learned objects: alone, and with SIFT (which can only add hits)
    cas = full["cascades"]
    assert {"cascade-3", "cascade-12", "sift+cascade-3", "cascade-3-no-filter",
            "cascade-3-by-neighbours"} <= set(cas)
    # the same cascades at stricter colour thresholds and cut to their first 2 stages
    assert {"cascade-3-c0.3", "cascade-12-c0.4", "cascade-3-s2", "cascade-24-s2-c0.3",
            "sift+cascade-3-s2-c0.4", "cascade-3-w0.7-c0.2", "sift+cascade-12-s2-w0.7-c0.2"
            } <= set(cas)
    md = (tmp_path / "objects-sim.md").read_text()
    assert "Viola–Jones cascade, 3 neighbours, cut to the first 2 stages, the loop's rule: " \
           "colour distance ≤ 0.3" in md
    assert "cut to the first 2 stages, the loop's rule: colour distance one way (the object " \
           "filling 0.7 of the window) ≤ 0.2" in md
    # the loop's rule with each cascade searching its fragments' window sizes only, the
    # colours over the window or over the box its object fills there, in its own pass
    sized = "s12-w0.7-c0.2-r0.5x2"
    assert {f"cascade-3-{sized}", f"cascade-3-{sized}-o", f"sift+cascade-12-{sized}-o"
            } <= set(cas)
    assert cas[f"cascade-3-{sized}-o"]["ms_per_frame_mean"] > 0
    assert "windows of 0.5-2 times its fragments' sizes, colours over the object's box " \
           "in the window" in md
    assert "ms per frame (all cascades, mean / p95)" in md
    trained = cas["cascade-3"]["training"]
    assert trained and all(1 <= t["stages"] <= 3 for t in trained.values())
    n_hits = lambda d: sum(int(v.split("/")[0]) for v in d["per_object_hits"].values())  # noqa: E731
    assert n_hits(cas["sift+cascade-3"]) >= max(n_hits(cas["cascade-3"]),
                                                 n_hits(full["detectors"]["sift"]))
    assert n_hits(cas["cascade-3"]) >= 1  # a held-out view found by a cascade
    # stricter keypoints beside the cascades: between the cascades alone and the union
    for n in ("5", "8"):
        mid = cas[f"sift-i{n}+cascade-3"]
        assert n_hits(cas["cascade-3"]) <= n_hits(mid) <= n_hits(cas["sift+cascade-3"])
        assert mid["false_positive_pct"] <= cas["sift+cascade-3"]["false_positive_pct"]
    assert "sift with >= 5 inliers or cascade (3 neighbours" in (
        tmp_path / "objects-sim.md").read_text()
    assert "Viola–Jones cascade, 3 neighbours" in (tmp_path / "objects-sim.md").read_text()
    # stricter inlier counts, read off the same detections: fewer hits and false positives
    sift = full["detectors"]["sift"]
    rows = [sift] + [sift["by_min_inliers"][k] for k in ("5", "6", "8")]
    for a, b in zip(rows, rows[1:], strict=False):
        assert b["detection_pct"] <= a["detection_pct"]
        assert b["false_positive_pct"] <= a["false_positive_pct"]
    assert "sift with >= 5 inliers" in (tmp_path / "objects-sim.md").read_text()
    # detection on the objects the catalogue wrapped in a photograph, from the same hits
    from curiosa.objects_bench import sim_photo_textured
    from curiosa.robot import object_catalogue
    from curiosa.scenes import list_backgrounds

    photos = [str(b[0]) for b in list_backgrounds(FIXTURES / "saliency_mini")]
    real = object_catalogue(4, photos[:4], seed=0)  # whatever the photographs
    assert sim_photo_textured(2, 2, 0) == [i + 1 for i in range(2) if real[i].texture]
    assert saved["protocol"]["photo_textured_objects"] == sim_photo_textured(2, 2, 0)
    pt = sift["photo_textured"]
    assert pt["objects"] == len(sim_photo_textured(2, 2, 0)) and 0 <= pt["detection_pct"] <= 100
    assert "objects wrapped in a photograph" in (tmp_path / "objects-sim.md").read_text()
    with pytest.raises(ParameterError, match="world"):
        run_objects_bench(coil=None, backgrounds=[], world="mars", out=tmp_path)
    with pytest.raises(ParameterError, match="cascade_params"):  # before any rendering
        run_objects_bench(coil=None, backgrounds=[], world="sim", out=tmp_path, cascades=True,
                          cascade_params={"n_stagez": 3})
    with pytest.raises(ParameterError, match="cascade_groups"):
        run_objects_bench(coil=None, backgrounds=[], world="sim", out=tmp_path, cascades=True,
                          cascade_groups="biggest")
    with pytest.raises(ParameterError, match="unknown configuration 'tabeltop'"):
        run_objects_bench(coil=None, backgrounds=[], world="sim", out=tmp_path,
                          config="tabeltop")
    with pytest.raises(ParameterError, match="t_area must be > 1"):
        run_objects_bench(coil=None, backgrounds=[], world="sim", out=tmp_path, t_area=1.0)


def test_the_bench_rerun_line_names_what_differs_from_the_command_defaults():
    from curiosa.objects_bench import _markdown_tail

    def rerun(sim, **protocol):
        r = {"full": {"detectors": {"sift": {"per_object_hits": {}}}}, "frame_budget": {},
             "protocol": {"seed": 0, "learn_views": [0] * 18, "p": 0.4, **protocol}}
        return next(x for x in _markdown_tail(r, ["sift"], sim) if x.startswith("Re-run"))

    thesis = {"t_chroma": 0.35, "t_area": 10.0}
    assert rerun(True, config="tabletop", p=0.4, grouping=thesis) == (
        "Re-run: `curiosa bench objects --world sim` (add `--quick` for a 5-object check).")
    assert "--config robot-mbd" in rerun(True, config="robot-mbd", grouping={
        "t_chroma": 0.25, "t_area": 2.0})
    line = rerun(False, config="robot-mbd", p=0.2, grouping={"t_chroma": 0.3, "t_area": 2.0})
    assert "--p 0.2 --t-chroma 0.3`" in line and "--config" not in line
    assert "--t-area 3" in rerun(False, config="default", grouping={**thesis, "t_area": 3.0})


@pytest.mark.parametrize("groups", ["linked", "sets"])
def test_sim_bench_cascades_of_linked_groups(tmp_path, monkeypatch, groups):
    """`bench objects --group-cascades --cascade-groups linked`: each learned object's
    linked detector groups merged, one cascade per object, and the links reported;
    `sets`: one cascade for every set of linked groups (the learning loop's rule)."""
    from curiosa import objects_bench
    from curiosa.objects_bench import run_objects_bench

    monkeypatch.setattr(objects_bench, "CASCADE_STAGE_POINTS", ())
    monkeypatch.setattr(objects_bench, "CASCADE_COLOUR_POINTS", ())
    r = run_objects_bench(coil=None, backgrounds=[FIXTURES / "saliency_mini"], n_objects=2,
                          seed=0, out=tmp_path, n_negatives=4, methods=("sift",),
                          progress=False, world="sim", cascades=True, cascade_groups=groups,
                          cascade_params={"n_positives": 80, "n_stages": 3})
    full = r["full"]
    cas = full["cascades"]["cascade-3"]
    links = cas["links"]
    per = links["fragments_per_object"]
    # linked: one cascade per learned object with a detector group, labelled by one of its
    # groups; sets: one per set, every detector group in exactly one
    n_objects = full["grouping"]["objects_with_detector_group"]
    assert len(per) == n_objects and links["linked_sets"] >= n_objects
    assert len(cas["training"]) == (n_objects if groups == "linked" else links["linked_sets"])
    assert all(v["linked_set"] >= v["largest_group"] >= 5 and v["groups"] >= 1
               for v in per.values())
    assert r["protocol"]["cascade_groups"] == groups
    md = (tmp_path / "objects-sim.md").read_text()
    assert "linked sets of detector groups" in md and f"--cascade-groups {groups}" in md


def test_sim_bench_learns_from_more_views_per_object():
    """`bench objects --world sim --learn-views N`: N learning frames per object, evenly over
    the turn, in three tutor sessions; the default is the COIL protocol's 18."""
    from curiosa.objects_bench import LEARN_ANGLES, sim_bench_scenes, sim_learn_angles

    assert sim_learn_angles() == LEARN_ANGLES
    assert sim_learn_angles(36)[:3] == [0.0, 10.0, 20.0]
    photos = sorted((FIXTURES / "saliency_mini" / "images").glob("*.jpg"))
    _, learned, _, learn, tests, _ = sim_bench_scenes(photos, n_objects=1, n_pool=1,
                                                      n_negatives=0, progress=False,
                                                      learn_views=6)
    assert learned == [1] and len(learn) == 6 and len(tests) == 9
    assert all(s.objects[0].label == 1 for s, _ in learn)
    for bad in (0, 10):
        with pytest.raises(ParameterError, match="learn_views"):
            sim_learn_angles(bad)
    from curiosa.objects_bench import run_objects_bench

    with pytest.raises(ParameterError, match="learn_views"):
        run_objects_bench(coil=None, backgrounds=[], world="coil", learn_views=36)


def test_coil_bench_learns_from_more_frames_per_object(tmp_path):
    """`bench objects --learn-views 54` on the composites: the 27 views that are not test
    views, twice, each frame a scene of its own; 18 keeps the old protocol."""
    from curiosa.objects_bench import (
        LEARN_ANGLES,
        TEST_ANGLES,
        bench_scenes,
        coil_learn_angles,
    )

    assert coil_learn_angles() == LEARN_ANGLES
    free = coil_learn_angles(27)
    assert len(set(free)) == 27 and not set(free) & set(TEST_ANGLES)
    assert coil_learn_angles(54) == free * 2
    for bad in (0, 36, 30):
        with pytest.raises(ParameterError, match="learn_views"):
            coil_learn_angles(bad)
    # a COIL-100 folder of 100 objects x 36 views, every one a real view of the fixtures
    src = sorted((FIXTURES / "coil").glob("obj*__0.png"))
    coil = tmp_path / "coil"
    coil.mkdir()
    for o in range(1, 101):
        for a in range(0, 360, 10):
            (coil / f"obj{o}__{a}.png").symlink_to(src[(o + a // 10) % len(src)])
    kw = dict(n_objects=2, seed=3, n_negatives=2)
    bgs = [FIXTURES / "saliency_mini"]
    _, learned, _, learn, tests, _ = bench_scenes(coil, bgs, learn_views=54, **kw)
    assert len(learn) == 2 * 54 and len(tests) == 2 * len(TEST_ANGLES) + 2
    assert [o for _, o in learn] == [learned[0]] * 54 + [learned[1]] * 54
    # repeated views are new scenes: another background or place for the second turn
    first, again = learn[0][0], learn[27][0]
    assert not np.array_equal(first.image, again.image)
    _, learned18, _, learn18, _, _ = bench_scenes(coil, bgs, **kw)
    assert learned18 == learned and len(learn18) == 2 * 18


def test_learn_objects_in_the_simulator(tmp_path):
    """`learn-objects --sim`: a tutor shows two objects to the simulated robot; the loop
    learns them into the memory, and a second run continues where the first stopped."""
    import subprocess
    import sys

    from curiosa.memory import Memory

    mem = tmp_path / "sim.mem"
    photos = FIXTURES / "saliency_mini" / "images"
    args = [sys.executable, "-m", "curiosa", "learn-objects", "--sim", "2", "--sim-photos",
            str(photos), "--memory", str(mem), "--min-members", "4", "-q"]
    p = subprocess.run([*args, "--max-frames", "20"], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    assert "20 new frame(s)" in p.stdout
    p = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "16 new frame(s) (20 already in memory)" in p.stdout
    with Memory(mem) as m:
        assert m.n_steps == 36 and m.has_image("sim0#000035")
        big = [g for g in m.groups() if g["n_members"] >= 4]
        assert len(big) >= 2 and m.detectors()  # both sessions gave a group, and detectors
    assert (tmp_path / "sim.mem.gallery" / "index.html").exists()
    p = subprocess.run([sys.executable, "-m", "curiosa", "learn-objects", "--sim", "1",
                        "--sim-photos", str(tmp_path / "none"), "--memory", str(mem)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode != 0 and "no such folder of photographs" in p.stderr
    assert "Traceback" not in p.stderr
    with Memory(mem) as m:
        assert m.n_steps == 36  # nothing lost


def test_sim_bench_with_a_640_by_480_camera(tmp_path):
    """`bench objects --world sim --frame 640x480`: the scenes are rendered at 640 x 480,
    the perception runs at 320 x 240 and the fragments and detectors are in full-frame
    pixels."""
    from curiosa.objects_bench import run_objects_bench

    r = run_objects_bench(coil=None, backgrounds=[FIXTURES / "saliency_mini"], n_objects=2,
                          seed=0, out=tmp_path, n_negatives=2, methods=("sift",),
                          progress=False, world="sim", frame=(640, 480))
    assert r["protocol"]["frame"] == [640, 480]
    md = (tmp_path / "objects-sim.md").read_text()
    assert "640 x 480 frames (extraction and grouping on the frame shrunk" in md
    assert "--frame 640x480" in md
    full = r["full"]
    assert full["extraction_iou50_pct"] >= 50  # masks mapped onto the 640 x 480 truth
    assert full["grouping"]["objects_with_detector_group"] >= 1


def test_tutor_show_turns_each_object(world):
    from curiosa.robot import tutor_show

    specs = object_catalogue(3, PHOTOS, seed=2)
    seen = list(tutor_show(world, specs[:2], specs[2:], views=4, seed=0))
    assert [s.name for s, _ in seen] == [specs[0].name] * 4 + [specs[1].name] * 4
    masks = [obs.truth["labels"] == 1 for _, obs in seen]
    assert all(m.sum() > 500 for m in masks)  # the shown object is in every view
    assert not np.array_equal(masks[0], masks[1])  # and it turns
    assert any((obs.truth["labels"] == 2).any() for _, obs in seen)  # a neighbour too
    with pytest.raises(ParameterError, match="views"):
        next(tutor_show(world, specs, views=0))
