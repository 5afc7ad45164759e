"""The on-line learning loop (Fig. 9) through the library and the ``learn-objects`` CLI."""

from __future__ import annotations

import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
from objects_support import STREAM, scene, view

from curiosa.errors import ParameterError
from curiosa.learning import (
    ObjectLearner,
    RecentFrames,
    best_cascade_windows,
    cascade_colour_box,
    cascade_window_sides,
    fragment_aspect,
    load_cascade,
    raw_cascade_windows,
    write_gallery,
)
from curiosa.memory import Memory
from curiosa.scenes import compose


def _plain_frames() -> list[tuple[str, np.ndarray, int]]:
    """Objects 1 then 19 turning on a plain table (salient), five views each."""
    rng = np.random.default_rng(0)
    out = []
    for o in (1, 19):
        for a in STREAM:
            bg = np.full((240, 320, 3), (150, 140, 130), np.uint8)
            bg = np.clip(bg + rng.normal(0, 4, bg.shape), 0, 255).astype(np.uint8)
            s = compose(bg, np.zeros((240, 320), bool), [(o, *view(o, a))], rng, [110])
            out.append((f"obj{o:02d}_{a:03d}", s.image, o))
    return out


@pytest.fixture(scope="module")
def frames():
    return _plain_frames()


def _group_of(mem: Memory, image_id: str) -> int:
    (row,) = [r for r in mem.fragment_rows() if r["image_id"] == image_id]
    return row["group_id"]


def test_learner_learns_then_detects_in_clutter(tmp_path, frames):
    path = tmp_path / "robot.mem"
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=3)
        trained = []
        for fid, img, _ in frames:
            res = learner.step(img, fid)
            trained += res.trained
        g1, g19 = _group_of(mem, "obj01_000"), _group_of(mem, "obj19_000")
        assert g1 != g19
        assert {g1, g19} <= set(trained) and len(learner.detector) >= 2
        sizes = {g["id"]: g["n_members"] for g in mem.groups()}
        assert sizes[g1] == 5 and sizes[g19] == 5
        # on a cluttered photograph, next to another object, where extraction alone
        # would not isolate it: found directly in the frame by its detector
        s = scene(1, 30, 16, 0, seed=4)
        res = learner.step(s.image, "clutter1")
        hit = [d for d in res.detections if d.label == g1]
        assert hit
        x, y, w, h = s.objects[0].bbox
        cx, cy = hit[0].center
        assert x <= cx <= x + w and y <= cy <= y + h
        obs = mem.observations("detection")
        assert obs[-1]["image_id"] == "clutter1" and obs[-1]["data"]["group_id"] == g1
        page = write_gallery(mem, tmp_path / "gallery")
    html = (tmp_path / "gallery" / "index.html").read_text()
    assert page.endswith("index.html")
    thumbs = re.findall(r'src="(groups/[^"]+\.png)"', html)
    assert len(thumbs) >= 10 and all((tmp_path / "gallery" / t).exists() for t in thumbs)
    # reopened: detectors come back from the memory
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=3)
        assert len(learner.detector) >= 2
        s = scene(19, 30, None, 1, seed=8)
        assert any(d.label == g19 for d in learner.detector.detect(s.image, budget_ms=None))


def run(*args):
    return subprocess.run([sys.executable, "-m", "curiosa", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_images_then_continue(tmp_path, frames):
    folder = tmp_path / "frames"
    folder.mkdir()
    for fid, img, _ in frames[:7]:
        cv2.imwrite(str(folder / f"{fid}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    mem, gallery = tmp_path / "m.mem", tmp_path / "g"
    p = run("learn-objects", "--images", str(folder), "--memory", str(mem), "--out",
            str(gallery), "--min-members", "3", "-q")
    assert p.returncode == 0, p.stderr
    assert "7 new frame(s)" in p.stdout and "1 object detector(s)" in p.stdout
    assert (gallery / "index.html").exists() and list((gallery / "groups").glob("*.png"))
    for fid, img, _ in frames[7:]:
        cv2.imwrite(str(folder / f"{fid}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    p = run("learn-objects", "--images", str(folder), "--memory", str(mem), "--out",
            str(gallery), "--min-members", "3", "-q")
    assert p.returncode == 0, p.stderr
    assert "3 new frame(s) (7 already in memory)" in p.stdout
    assert "2 object detector(s)" in p.stdout
    # the cascade options reach the learner (nothing new to learn from here)
    p = run("learn-objects", "--images", str(folder), "--memory", str(mem), "--out",
            str(gallery), "--min-members", "3", "-q", "--cascade", "--cascade-size-range",
            "0", "--no-cascade-object-box", "--cascade-frames", "80", "--cascade-workers", "0")
    assert p.returncode == 0, p.stderr
    assert "(10 already in memory)" in p.stdout
    with Memory(mem) as m:
        assert m.n_steps == 10
        # made with robot-mbd (the default for images): its grouping's thresholds
        assert (m.grouper.t_chroma, m.grouper.t_area) == (0.25, 2.0)
    # another threshold cannot continue this memory, which is left as it was
    p = run("learn-objects", "--images", str(folder), "--memory", str(mem), "-q",
            "--t-chroma", "0.35")
    assert p.returncode == 2 and "cannot continue it with" in p.stderr
    assert "'t_chroma': 0.25" in p.stderr
    with Memory(mem) as m:
        assert m.n_steps == 10 and m.grouper.t_chroma == 0.25
    p = run("learn-objects", "--images", str(folder), "--memory", str(mem), "-q",
            "--t-area", "3")
    assert p.returncode == 2 and "'t_area': 2.0" in p.stderr
    # its own thresholds, named, continue it
    p = run("learn-objects", "--images", str(folder), "--memory", str(mem), "-q",
            "--t-area", "2", "--t-chroma", "0.25")
    assert p.returncode == 0, p.stderr
    assert "(10 already in memory)" in p.stdout
    # a new memory takes what is asked, the rest from its configuration
    p = run("learn-objects", "--images", str(folder), "--memory", str(tmp_path / "b.mem"),
            "-q", "--t-area", "4", "--max-frames", "1")
    assert p.returncode == 0, p.stderr
    with Memory(tmp_path / "b.mem") as m:
        assert (m.grouper.t_chroma, m.grouper.t_area, m.n_steps) == (0.25, 4.0, 1)


def test_cli_video(tmp_path, frames):
    video = tmp_path / "turntable.avi"
    wr = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 240))
    assert wr.isOpened()
    for _, img, _ in frames[:5]:
        wr.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    wr.release()
    mem = tmp_path / "v.mem"
    p = run("learn-objects", "--video", str(video), "--memory", str(mem), "--min-members",
            "3", "-q")
    assert p.returncode == 0, p.stderr
    assert "5 new frame(s)" in p.stdout
    assert (tmp_path / "v.mem.gallery" / "index.html").exists()
    with Memory(mem) as m:
        assert m.has_image("turntable.avi#000004")


def test_cli_errors(tmp_path):
    p = run("learn-objects", "--memory", str(tmp_path / "m.mem"))
    assert p.returncode == 2 and "exactly one of" in p.stderr
    notes = tmp_path / "notes.txt"
    notes.write_text("do not overwrite me")
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(notes))
    assert p.returncode == 2 and "not a curiosa memory" in p.stderr
    assert notes.read_text() == "do not overwrite me"
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--cascade", "--cascade-max-colour", "1.5")
    assert p.returncode == 2 and "--cascade-max-colour" in p.stderr
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--cascade", "--cascade-stages", "-1")
    assert p.returncode == 2 and "--cascade-stages must be >= 0" in p.stderr
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--cascade", "--cascade-colour-share", "1.2")
    assert p.returncode == 2 and "--cascade-colour-share must be in [0, 1]" in p.stderr
    for bad in ("2,3", "0.5", "half,2"):
        p = run("learn-objects", "--images", str(tmp_path), "--memory",
                str(tmp_path / "c.mem"), "--cascade", "--cascade-size-range", bad)
        assert p.returncode == 2 and "--cascade-size-range must be LOW,HIGH" in p.stderr
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--cascade", "--cascade-frames", "59")
    assert p.returncode == 2 and "--cascade-frames must be >= 60" in p.stderr
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--cascade", "--cascade-workers", "-1")
    assert p.returncode == 2 and "--cascade-workers must be >= 0" in p.stderr
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--t-chroma", "1.5")
    assert p.returncode == 2 and "t_chroma must be in (0, 1]" in p.stderr
    p = run("learn-objects", "--images", str(tmp_path), "--memory", str(tmp_path / "c.mem"),
            "--t-area", "1")
    assert p.returncode == 2 and "t_area must be > 1" in p.stderr
    assert not (tmp_path / "c.mem").exists()  # refused before anything is written
    assert "objects" in run("bench", "--help").stdout


#: a small cascade: a few stages from few positives (seconds, not minutes, per group)
SMALL_CASCADE = {"n_positives": 300, "n_stages": 6, "max_features": 3000,
                 "max_training_time": None}


def _plain_view(obj: int, angle: int, seed: int):
    rng = np.random.default_rng(seed)
    bg = np.full((240, 320, 3), (150, 140, 130), np.uint8)
    bg = np.clip(bg + rng.normal(0, 4, bg.shape), 0, 255).astype(np.uint8)
    return compose(bg, np.zeros((240, 320), bool), [(obj, *view(obj, angle))], rng, [110])


def _held_out_view_found(learner: ObjectLearner, obj: int, gid: int) -> None:
    """A view of ``obj`` never shown is found on the object by ``gid``'s cascade alone."""
    s = _plain_view(obj, 60, seed=3)
    res = learner.step(s.image, f"held_out{obj}")
    x, y, w, h = s.objects[0].bbox
    on_object = [c.label for c in res.cascade_detections
                 if x <= c.center[0] <= x + w and y <= c.center[1] <= y + h]
    assert on_object == [gid], (obj, res.cascade_detections)


def test_cascades_learned_in_the_loop_find_a_held_out_view(tmp_path, frames):
    path = tmp_path / "c.mem"
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=3, retrain_growth=10, cascade=True,
                                cascade_params=SMALL_CASCADE)
        for fid, img, _ in frames:
            learner.step(img, fid)
        g1, g19 = _group_of(mem, "obj01_000"), _group_of(mem, "obj19_000")
        assert {g1, g19} <= set(learner.cascades)
        stored = {(d["group_id"], d["kind"]): d for d in mem.detectors()}
        meta = stored[(g1, "cascade-opencv-xml")]["meta"]
        assert meta["stages"] >= 1 and meta["weak"] >= meta["stages"]
        assert (g1, "keypoints-sift") in stored
        page = write_gallery(mem, tmp_path / "gallery")
    assert "cascade-opencv-xml" in (tmp_path / "gallery" / "index.html").read_text()
    assert page.endswith("index.html")
    # reopened: the cascades come back from the memory and run on every frame
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=3, cascade=True, cascade_params=SMALL_CASCADE)
        assert set(learner.cascades) >= {g1, g19}
        # views never shown. Both small cascades fire on both objects (two boxes of one
        # shape); the place goes to the group whose colours the window matches.
        for obj, gid in ((1, g1), (19, g19)):
            _held_out_view_found(learner, obj, gid)
            obs = [o["data"] for o in mem.observations("detection")
                   if o["image_id"] == f"held_out{obj}" and o["data"]["detector"] == "cascade"]
            assert any(o["group_id"] == gid for o in obs)
            assert all(o["neighbours"] > learner.cascade_neighbours for o in obs)
        full = raw_cascade_windows(learner.cascades, _plain_view(1, 60, seed=4).image)
        # each cascade searches only windows about its fragments' sizes: exactly those
        # of every size whose side lies in that range
        sides = learner.cascade_sides_
        assert set(sides) == set(learner.cascades)
        limited = raw_cascade_windows(learner.cascades, _plain_view(1, 60, seed=4).image,
                                      sides)
        for gid, (lo, hi) in sides.items():
            boxes = [m.bbox for m in mem.grouper.group(gid).members]
            assert (lo, hi) == cascade_window_sides(boxes)
            assert 24 < lo < hi
            assert {tuple(b) for b in limited[gid]} == {
                tuple(b) for b in full[gid] if lo <= b[2] <= hi}
        assert sum(len(v) for v in limited.values()) < sum(len(v) for v in full.values())
    with Memory(path) as mem:
        every = ObjectLearner(mem, min_members=3, cascade=True, cascade_size_range=None)
        assert every.cascade_sides_ == {} and set(every.cascades) >= {g1, g19}
    # reopened with the cascades cut to their first stage: they accept every window the
    # whole cascades accept, and more; the memory still holds every stage
    with Memory(path) as mem:
        cut = ObjectLearner(mem, min_members=3, cascade=True, cascade_stages=1)
        first = raw_cascade_windows(cut.cascades, _plain_view(1, 60, seed=4).image)
        assert set(first) == set(full)
        for gid in full:
            assert {tuple(b) for b in full[gid]} <= {tuple(b) for b in first[gid]}
        assert sum(len(v) for v in first.values()) > sum(len(v) for v in full.values())
        assert all(d["meta"]["stages"] > 1 for d in mem.detectors("cascade-opencv-xml"))
        for bad in (0, 1.5, True):
            with pytest.raises(ParameterError, match="cascade_stages"):
                ObjectLearner(mem, cascade=True, cascade_stages=bad)


def _windows(x: int, y: int, side: int, n: int, seed: int) -> np.ndarray:
    """``n`` raw windows jittered around one place, as a cascade reports an object."""
    rng = np.random.default_rng(seed)
    j = rng.integers(-2, 3, size=(n, 2))
    return np.array([[x + a, y + b, side, side] for a, b in j])


def test_best_cascade_windows_one_window_per_object_and_one_object_per_place():
    raw = {
        7: np.concatenate([_windows(50, 40, 60, 12, 0), _windows(200, 100, 40, 5, 1)]),
        8: _windows(55, 45, 50, 6, 2),  # weaker, centred inside object 7's window
        9: _windows(240, 20, 30, 3, 3),  # too few neighbours for the default 3
    }
    dets = best_cascade_windows(raw)
    assert [d.label for d in dets] == [7]
    (d,) = dets
    assert d.neighbours == 12 and abs(d.bbox[0] - 50) <= 2 and abs(d.bbox[2] - 60) <= 2
    # with a lower threshold object 9 counts; object 8 still loses its place to 7
    assert sorted(d.label for d in best_cascade_windows(raw, min_neighbours=2)) == [7, 9]
    # stricter than every group: nothing
    assert best_cascade_windows(raw, min_neighbours=12) == []
    # object 7 only at small sizes: its second place wins, and object 8 is free again
    dets = best_cascade_windows(raw, sizes={7: (30, 45), 8: (0, 99), 9: (0, 99)})
    assert {d.label: d.neighbours for d in dets} == {8: 6, 7: 5}


def test_best_cascade_windows_gives_a_shared_place_to_the_matching_colour():
    from curiosa.grouping import describe_crop

    rng = np.random.default_rng(0)
    frame = np.clip(rng.normal(128, 6, (240, 320, 3)), 0, 255).astype(np.uint8)
    frame[40:100, 50:110] = (200, 30, 30)  # a red object
    red = describe_crop(frame[46:94, 56:104]).chroma
    blue = describe_crop(np.full((20, 20, 3), (30, 40, 200), np.uint8)).chroma
    # the blue object's cascade fires on the red one with more windows than the red's
    raw = {1: _windows(50, 40, 60, 12, 0), 2: _windows(52, 42, 58, 6, 1)}
    chroma = {1: blue, 2: red}
    assert [d.label for d in best_cascade_windows(raw)] == [1]
    (d,) = best_cascade_windows(raw, image=frame, chroma=chroma)
    assert d.label == 2 and d.neighbours == 6
    # the colour only settles a shared place: alone, the blue cascade keeps its window
    assert [d.label for d in best_cascade_windows({1: raw[1]}, image=frame,
                                                   chroma=chroma)] == [1]
    # unless windows far from their group's colours are dropped
    assert best_cascade_windows({1: raw[1]}, image=frame, chroma=chroma,
                                max_colour_distance=0.6) == []
    assert [d.label for d in best_cascade_windows(raw, image=frame, chroma=chroma,
                                                   max_colour_distance=0.6)] == [2]
    with pytest.raises(ParameterError, match="max_colour_distance"):
        best_cascade_windows(raw, max_colour_distance=0.6)


def test_colour_share_forgives_the_background_around_an_object():
    from curiosa.grouping import describe_crop

    rng = np.random.default_rng(0)
    frame = np.clip(rng.normal(128, 6, (240, 320, 3)), 0, 255).astype(np.uint8)
    frame[100:160, 50:80] = (200, 30, 30)  # a red object filling half of its window
    frame[100:160, 200:260] = (30, 40, 200)  # and a blue one filling its window
    red = describe_crop(frame[100:160, 50:80]).chroma
    on_red, on_blue = _windows(35, 100, 60, 8, 0), _windows(200, 100, 60, 8, 1)
    keep = lambda raw, **kw: best_cascade_windows(  # noqa: E731
        raw, image=frame, chroma={1: red}, max_colour_distance=0.3, **kw)
    # symmetric: the grey half of the window is as far from red as the other colours
    assert keep({1: on_red}) == []
    (d,) = keep({1: on_red}, colour_share=0.5)
    assert 35 - 3 <= d.bbox[0] <= 35 + 3
    # one way, the group's colours must still be there
    assert keep({1: on_blue}, colour_share=0.5) == []
    for bad in (0.0, 1.5):
        with pytest.raises(ParameterError, match="colour_share"):
            keep({1: on_red}, colour_share=bad)


def test_colours_over_the_box_a_long_object_fills_in_its_window():
    from curiosa.grouping import describe_crop

    rng = np.random.default_rng(0)
    frame = np.clip(rng.normal(128, 6, (240, 320, 3)), 0, 255).astype(np.uint8)
    # a red bar three times as wide as high, in the square window a cascade finds it
    # with: its width fills 84 % of the window, its height 28 %
    frame[124:141, 105:155] = (200, 30, 30)
    red = describe_crop(frame[124:141, 105:155]).chroma
    on_red = _windows(100, 102, 60, 8, 0)
    keep = lambda **kw: best_cascade_windows(  # noqa: E731
        {1: on_red}, image=frame, chroma={1: red}, max_colour_distance=0.2,
        colour_share=0.7, **kw)
    assert keep() == []  # the window without its margin is mostly grey
    (d,) = keep(aspects={1: 50 / 17})
    assert d.label == 1
    # a group of another shape (a standing bar) looks at the grey above and below
    assert keep(aspects={1: 17 / 50}) == []
    assert keep(aspects={2: 50 / 17}) == []  # no shape for this group: the window
    # the box: centred, the larger side filling 1 - 2 * margin of the window
    assert cascade_colour_box((100, 100, 60, 60), 3.0) == (105, 121, 50, 17)
    assert cascade_colour_box((100, 100, 60, 60), 1 / 3) == (121, 105, 17, 50)
    assert cascade_colour_box((100, 100, 60, 60)) == (106, 106, 48, 48)
    assert cascade_colour_box((0, 0, 50, 50), 1000.0)[3] == 1
    assert fragment_aspect([(0, 0, 50, 17), (9, 9, 30, 10), (0, 0, 10, 50)]) == 50 / 17
    with pytest.raises(ParameterError, match="at least one fragment"):
        fragment_aspect([])


def test_cascade_errors_name_the_problem(tmp_path, frames):
    with Memory(tmp_path / "e.mem") as mem:
        with pytest.raises(ParameterError, match="cascade_params"):
            ObjectLearner(mem, cascade=True, cascade_params={"n_stagez": 3})
        with pytest.raises(ParameterError, match="min_hit_rate"):
            ObjectLearner(mem, cascade=True, cascade_params={"min_hit_rate": 2.0})
        for bad in (-1, 2.5, "3", True):
            with pytest.raises(ParameterError, match="cascade_neighbours"):
                ObjectLearner(mem, cascade=True, cascade_neighbours=bad)
        for bad in (0.0, 1.5, "0.6", True):
            with pytest.raises(ParameterError, match="cascade_max_colour"):
                ObjectLearner(mem, cascade=True, cascade_max_colour=bad)
            with pytest.raises(ParameterError, match="cascade_colour_share"):
                ObjectLearner(mem, cascade=True, cascade_colour_share=bad)
        for bad in ((0.0, 2.0), (1.2, 2.0), (0.5, 0.9), (0.5,), "ab", 3):
            with pytest.raises(ParameterError, match="cascade_size_range"):
                ObjectLearner(mem, cascade=True, cascade_size_range=bad)
            with pytest.raises(ParameterError, match="size_range"):
                cascade_window_sides([(0, 0, 10, 20)], bad)
        with pytest.raises(ParameterError, match="at least one fragment"):
            cascade_window_sides([])
        with pytest.raises(ParameterError, match="margin"):
            cascade_window_sides([(0, 0, 10, 20)], margin=0.5)
        # the windows a fragment 20 px high fills, at margin 0.08: 23.8 px
        assert cascade_window_sides([(0, 0, 10, 20), (5, 5, 40, 30)], (0.5, 2.0)) == (11, 96)
        assert cascade_window_sides([(0, 0, 10, 20)], (1, float("inf"))) == (23, 0)
        learner = ObjectLearner(mem, min_members=1)
        learner.step(frames[0][1], frames[0][0])
        gid = _group_of(mem, frames[0][0])
        with mem.step():
            mem.put_detector(gid, "cascade-opencv-xml", b"<opencv_storage>broken", 1)
    with Memory(tmp_path / "e.mem") as mem:
        with pytest.raises(ParameterError, match=f"cascade of group {gid}"):
            ObjectLearner(mem, cascade=True)
        # without cascades the memory still opens and recognises what it learned
        assert len(ObjectLearner(mem, min_members=1).detector) == 1
    with pytest.raises(ParameterError, match="cv2.CascadeClassifier"):
        load_cascade("not xml at all")


def _truck_frame(angles, seed: int) -> np.ndarray:
    """The truck at each of ``angles`` (one copy per angle) on a plain table."""
    rng = np.random.default_rng(seed)
    bg = np.full((240, 320, 3), (150, 140, 130), np.uint8)
    bg = np.clip(bg + rng.normal(0, 4, bg.shape), 0, 255).astype(np.uint8)
    items = [(19, *view(19, a)) for a in angles]
    return compose(bg, np.zeros((240, 320), bool), items, rng, [100] * len(items)).image


def test_linked_cascades_learn_from_every_group_of_their_object(tmp_path):
    """A set of linked groups has one cascade, under its largest group, learned from all
    of its groups' fragments; without links each group has its own."""
    # the truck alone, then two trucks per frame: one image gives one group one
    # fragment, so the second truck starts a second group of the same object
    stream = [((a,), f"one{a}") for a in (0, 10, 20, 30, 40)] + [
        ((a, b), f"two{a}") for a, b in ((0, 20), (10, 30), (20, 40), (30, 60), (40, 0))]
    stored = {}
    for link in (False, True):
        with Memory(tmp_path / f"{link}.mem") as mem:
            learner = ObjectLearner(mem, min_members=3, retrain_growth=10, cascade=True,
                                    cascade_params=SMALL_CASCADE, cascade_link=link)
            for k, (angles, fid) in enumerate(stream):
                learner.step(_truck_frame(angles, k), fid)
            first = _group_of(mem, "one0")
            (second,) = {d["group_id"] for d in mem.detectors("keypoints-sift")} - {first}
            stored[link] = {d["group_id"]: d["meta"] for d in mem.detectors("cascade-opencv-xml")}
            assert set(learner.cascades) == set(stored[link])
            n_first = len(mem.fragment_rows(first))
    assert set(stored[False]) == {first, second}
    assert stored[False][second]["linked_groups"] == []
    assert stored[False][second]["positives"] == 3
    # the second group's keypoint detector was trained after the first one's, found the
    # first group's fragments and linked the two: their set's cascade replaced the first
    # group's own, under the first (the larger) group, learning from both
    assert set(stored[True]) == {first}
    linked = stored[True][first]
    assert linked["linked_groups"] == [second]
    assert 3 + 5 < linked["positives"] <= 3 + n_first
    # the links are kept with the keypoint detectors: a reopened memory has them
    with Memory(tmp_path / "True.mem") as mem:
        reopened = ObjectLearner(mem, min_members=3, cascade=True, cascade_link=True)
        assert reopened.links_ == {first: {second}, second: {first}}
        assert reopened.linked_set(first) == {first, second}
        kp = {d["group_id"]: d["meta"] for d in mem.detectors("keypoints-sift")}
        assert kp[second]["links"] == [first]
        # the set's cascade searches the sizes of both groups' fragments
        grouper = mem.grouper
        assert set(reopened.cascades) == set(reopened.cascade_sides_) == {first}
        assert reopened.cascade_sides_[first] == cascade_window_sides(
            [m.bbox for g in (first, second) for m in grouper.group(g).members])
    with Memory(tmp_path / "False.mem") as mem:
        assert ObjectLearner(mem, min_members=3, cascade=True).links_ == {}
    # links read back but not wanted: the cascades retrained now (both groups grew by
    # more than 1.5 since) learn from their own groups only, and the links stay stored
    with Memory(tmp_path / "True.mem") as mem:
        alone = ObjectLearner(mem, min_members=3, cascade=True, cascade_link=False,
                              cascade_params=SMALL_CASCADE)
        assert alone.links_ == {first: {second}, second: {first}}
        assert set(alone.step(_truck_frame((10,), 99), "again").trained) == {first, second}
        meta = {d["group_id"]: d["meta"] for d in mem.detectors("cascade-opencv-xml")}
        for g in (first, second):
            assert meta[g]["linked_groups"] == []
            assert meta[g]["positives"] == len(mem.fragment_rows(g))
    # linking again: the first group that is due retrains its set's one cascade, and the
    # other group's own cascade is dropped, from the memory and from the detection
    with Memory(tmp_path / "True.mem") as mem:
        joined = ObjectLearner(mem, min_members=3, retrain_growth=1.01, cascade=True,
                               cascade_params=SMALL_CASCADE)
        assert joined.links_ == {first: {second}, second: {first}}
        assert set(joined.cascades) == {first, second}
        assert len(joined.step(_truck_frame((20,), 98), "joined").trained) == 1
        owner = joined.cascade_owner({first, second})
        assert owner == max((first, second), key=lambda g: len(mem.fragment_rows(g)))
        assert set(joined.cascades) == set(joined.cascade_sides_) == {owner}
        (row,) = mem.detectors("cascade-opencv-xml")
        assert row["group_id"] == owner
        assert row["meta"]["linked_groups"] == [({first, second} - {owner}).pop()]
        assert row["meta"]["positives"] == sum(len(mem.fragment_rows(g))
                                               for g in (first, second))
    with Memory(tmp_path / "True.mem") as mem:
        assert set(ObjectLearner(mem, cascade=True).cascades) == {owner}
        assert mem.drop_detector(owner, "cascade-opencv-xml")
        assert not mem.drop_detector(owner, "cascade-opencv-xml")
        assert mem.detectors("cascade-opencv-xml") == []


def _painted_copies_reference(stream, per_group: int, other: int):
    """The loop's negatives as it kept them until session 25: a painted copy of the frame
    per fragment (its own box black) in its group's list of the latest ``per_group``,
    and the latest ``other`` frames with every box black."""
    from collections import deque

    own, latest = {}, deque(maxlen=other)
    for _, image, boxes, gids in stream:
        bg = image.copy()
        for (x, y, w, h), gid in zip(boxes, gids, strict=True):
            neg = image.copy()
            neg[y : y + h, x : x + w] = 0
            bg[y : y + h, x : x + w] = 0
            own.setdefault(gid, deque(maxlen=per_group)).append(neg)
        latest.append(bg)
    return own, list(latest)


def _frame_stream(n: int, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        image = rng.integers(1, 256, (24, 32, 3), dtype=np.uint8)
        m = int(rng.integers(0, 4))
        boxes = [(int(rng.integers(0, 20)), int(rng.integers(0, 14)), int(rng.integers(1, 12)),
                  int(rng.integers(1, 10))) for _ in range(m)]
        gids = [int(v) for v in rng.choice(6, size=m, replace=False)]
        out.append((f"f{k}", image, boxes, gids))
    return out


def test_recent_frames_paint_the_negatives_the_per_fragment_copies_did():
    stream = _frame_stream(40, seed=1)
    frames = RecentFrames(max_frames=40, per_group=4, other=7)
    for image_id, image, boxes, gids in stream:
        frames.add(image_id, image, boxes, gids)
        image[:] = 7  # the caller's buffer may be reused: the frames keep their own copy
    own, latest = _painted_copies_reference(_frame_stream(40, seed=1), 4, 7)
    assert len(frames) == 40
    for gids in ([0], [3, 1], [0, 1, 2, 3, 4, 5]):
        got = frames.own(gids)
        want = [f for g in gids for f in own.get(g, ())]
        assert len(got) == len(want) > 0
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
    got = frames.latest()
    assert len(got) == 7 and all(np.array_equal(a, b) for a, b in zip(got, latest, strict=True))


def test_recent_frames_hold_only_the_latest_frames():
    stream = _frame_stream(50, seed=2)
    frames = RecentFrames(max_frames=10, per_group=20, other=5)
    for image_id, image, boxes, gids in stream:
        frames.add(image_id, image, boxes, gids)
        assert len(frames) <= 10
    kept = {i for i, *_ in stream[-10:]}
    # a group's own negatives are those of its frames among the latest ten, in order
    for gid in range(6):
        want = [(i, b) for i, _, boxes, gids in stream for b, g in zip(boxes, gids, strict=True)
                if g == gid and i in kept][-20:]
        got = frames.own([gid])
        assert len(got) == len(want)
        for arr, (i, (x, y, w, h)) in zip(got, want, strict=True):
            image = next(im for j, im, *_ in stream if j == i)
            assert not arr[y : y + h, x : x + w].any()
            outside = np.ones(image.shape[:2], bool)
            outside[y : y + h, x : x + w] = False
            assert np.array_equal(arr[outside], image[outside])
    assert len(frames.latest()) == 5
    # forgetting a frame takes it from every group and from the latest
    last_id, _, boxes, gids = stream[-1]
    frames.forget(last_id)
    assert len(frames) == 9 and len(frames.latest()) == 4
    for gid in gids:
        assert len(frames.own([gid])) == sum(
            1 for i, _, _, gs in stream[-10:-1] if gid in gs)
    frames.forget("never seen")  # nothing to drop
    assert len(frames) == 9
    with pytest.raises(ParameterError, match="max_frames"):
        RecentFrames(max_frames=4, other=5)


def test_a_refused_or_failed_step_keeps_the_frames_learned_before(tmp_path, frames):
    with Memory(tmp_path / "f.mem") as mem:
        learner = ObjectLearner(mem, min_members=100, cascade=True)
        fid, img, _ = frames[0]
        learner.step(img, fid)
        assert len(learner.frames_) == 1
        held = learner.frames_.latest()
        with pytest.raises(ValueError, match="already in the memory"):
            learner.step(frames[1][1], fid)  # the same id again: refused
        assert len(learner.frames_) == 1
        assert np.array_equal(learner.frames_.latest()[0], held[0])
        # a step that fails after the grouping is rolled back, and so is its frame
        learner.min_members = 1
        learner._train_keypoints = lambda gid: (_ for _ in ()).throw(RuntimeError("disk"))
        with pytest.raises(RuntimeError, match="disk"):
            learner.step(frames[1][1], frames[1][0])
        assert len(learner.frames_) == 1 and not mem.has_image(frames[1][0])
        with pytest.raises(ParameterError, match="cascade_frames"):
            ObjectLearner(mem, cascade=True, cascade_frames=10)


def test_a_reopened_memory_trains_its_groups_already_due(tmp_path, frames):
    path = tmp_path / "d.mem"
    ones = [f for f in frames if f[2] == 1]
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=100)
        for fid, img, _ in ones:
            assert learner.step(img, fid).trained == []
        g1 = _group_of(mem, ones[0][0])
        assert len(mem.grouper.group(g1)) == len(ones)
    with Memory(path) as mem:
        # the first frame shows the other object only: object 1's group is due all the same
        fid, img, _ = next(f for f in frames if f[2] == 19)
        res = ObjectLearner(mem, min_members=3).step(img, fid)
        assert g1 not in res.group_ids and g1 in res.trained


def test_a_group_without_keypoints_has_no_detector_now_or_reopened(tmp_path):
    path = tmp_path / "k.mem"
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=3)
        for k in range(3):  # a soft red disc: salient, but nothing for SIFT to hold on to
            img = np.full((240, 320, 3), 140, np.uint8)
            cv2.circle(img, (150 + 3 * k, 120), 16, (200, 40, 40), -1)
            res = learner.step(cv2.GaussianBlur(img, (0, 0), 2), f"disc{k}")
        (gid,) = res.trained
        (row,) = mem.detectors("keypoints-sift")
        assert row["group_id"] == gid and row["meta"]["templates"] == 0
        assert len(learner.detector) == 0
    with Memory(path) as mem:
        reopened = ObjectLearner(mem, min_members=3)
        assert len(reopened.detector) == 0 and reopened.trained_at == {gid: 3}


def test_a_cascade_without_a_stage_does_not_stop_the_learning(tmp_path, frames):
    # the time runs out before the first stage: the step still learns the keypoints, and
    # the set is tried again at its next training
    with Memory(tmp_path / "t.mem") as mem:
        learner = ObjectLearner(mem, min_members=3, cascade=True,
                                cascade_params={**SMALL_CASCADE, "max_training_time": 1e-9})
        trained = []
        for fid, img, _ in frames:
            trained += learner.step(img, fid).trained
        assert trained and len(learner.detector) >= 1
        assert learner.cascades == {} and mem.detectors("cascade-opencv-xml") == []
        assert mem.n_steps == len(frames)


def test_the_windows_are_grouped_as_opencv_groups_them():
    from curiosa.detectors.cascade import group_rectangles

    rng = np.random.default_rng(5)
    for t in range(400):
        n = int(rng.integers(0, 40)) if t % 4 else int(rng.integers(40, 300))
        centres = rng.integers(0, 260, (3, 2))
        rows = []
        for _ in range(n):  # windows around a few places, at a cascade's scales
            cx, cy = centres[rng.integers(0, 3)]
            side = int(rng.choice([20, 24, 29, 35, 42, 50]))
            rows.append((int(cx + rng.integers(-8, 9)), int(cy + rng.integers(-8, 9)), side,
                         side if rng.random() < 0.7 else int(side * 1.3)))
        r = np.array(rows, np.int64).reshape(-1, 4)
        threshold = int(rng.integers(0, 6))
        eps = 0.2 if t % 3 else float(rng.choice([0.05, 0.1, 0.5, 1.0]))
        want, want_w = cv2.groupRectangles([tuple(int(v) for v in b) for b in r], threshold,
                                           eps)
        got, got_w = group_rectangles(r, threshold, eps)
        assert np.array_equal(np.asarray(want).reshape(-1, 4), got), t
        assert np.array_equal(np.asarray(want_w).ravel(), got_w), t
    # a weak cascade's windows: a grid over the frame at every scale, some left out
    rows = []
    side = 24.0
    while side < 120:
        w = int(round(side))
        step = max(1, round(2 * side / 24))
        rows += [(x, y, w, w + (x % 3)) for y in range(0, 240 - w, step)
                 for x in range(0, 320 - w, step) if rng.random() < 0.25]
        side *= 1.1
    r = np.array(rows, np.int64)
    assert len(r) > 3000
    want, want_w = cv2.groupRectangles([tuple(int(v) for v in b) for b in r], 3, 0.2)
    got, got_w = group_rectangles(r, 3, 0.2)
    assert np.array_equal(np.asarray(want).reshape(-1, 4), got)
    assert np.array_equal(np.asarray(want_w).ravel(), got_w)


def test_cascades_trained_off_the_loop_find_a_held_out_view(tmp_path, frames):
    path = tmp_path / "bg.mem"
    with Memory(path) as mem:
        with ObjectLearner(mem, min_members=3, retrain_growth=10, cascade=True,
                           cascade_params=SMALL_CASCADE, cascade_workers=1) as learner:
            queued = False
            for fid, img, _ in frames:
                res = learner.step(img, fid)
                if res.trained and not queued:
                    # the step is over while its set's cascade trains on the worker
                    queued = True
                    assert learner.cascades_training_ == [frozenset(res.trained)]
                    assert not learner.cascades and not mem.detectors("cascade-opencv-xml")
            steps = mem.n_steps
        # leaving the block waited for the cascades still training: each stored in a
        # step of its own
        g1, g19 = _group_of(mem, "obj01_000"), _group_of(mem, "obj19_000")
        assert set(learner.cascades) == {g1, g19}
        assert not learner.cascades_training_ and not learner.cascades_waiting_
        stored = {d["group_id"]: d["meta"] for d in mem.detectors("cascade-opencv-xml")}
        assert set(stored) == {g1, g19}
        for gid in (g1, g19):
            assert stored[gid]["stages"] >= 1
            assert 3 <= stored[gid]["positives"] <= len(mem.grouper.group(gid))
        assert steps <= mem.n_steps <= steps + 2
    with Memory(path) as mem:  # reopened, the cascades run on frames never shown
        learner = ObjectLearner(mem, min_members=3, retrain_growth=10, cascade=True,
                                cascade_params=SMALL_CASCADE, cascade_workers=1)
        assert set(learner.cascades) == {g1, g19} and not learner.cascades_waiting_
        for obj, gid in ((1, g1), (19, g19)):
            _held_out_view_found(learner, obj, gid)
        assert learner.finish() == 0  # nothing was due


def test_a_reopened_memory_queues_the_sets_without_a_cascade(tmp_path, frames):
    path = tmp_path / "kp.mem"
    with Memory(path) as mem:  # keypoint detectors only
        learner = ObjectLearner(mem, min_members=3)
        for fid, img, _ in frames:
            learner.step(img, fid)
        g1, g19 = _group_of(mem, "obj01_000"), _group_of(mem, "obj19_000")
        steps = mem.n_steps
    with Memory(path) as mem:
        learner = ObjectLearner(mem, min_members=3, cascade=True, cascade_params=SMALL_CASCADE,
                                cascade_workers=1)
        assert learner.cascades_waiting_ == [frozenset({g1}), frozenset({g19})]
        assert learner.finish(progress=True) == 2
        assert set(learner.cascades) == {g1, g19} and mem.n_steps == steps + 2
    with Memory(path) as mem:
        assert {d["group_id"] for d in mem.detectors("cascade-opencv-xml")} == {g1, g19}
        again = ObjectLearner(mem, min_members=3, cascade=True, cascade_workers=1)
        assert not again.cascades_waiting_ and set(again.cascades) == {g1, g19}
        # not waited for: what was trained is kept, the rest is queued at the next start
        assert again.finish(wait=False) == 0


def test_a_trained_cascade_survives_a_failed_step(tmp_path, frames, monkeypatch):
    with Memory(tmp_path / "f.mem") as mem:
        learner = ObjectLearner(mem, min_members=3, retrain_growth=10, cascade=True,
                                cascade_params=SMALL_CASCADE, cascade_workers=1)
        k = 0
        while not learner.cascades_training_:
            learner.step(frames[k][1], frames[k][0])
            k += 1
        (linked,) = learner.cascades_training_
        while not learner._jobs.finished(wait=None):  # until it has trained
            pass

        def fails(*_):
            raise RuntimeError("disk full")

        monkeypatch.setattr(learner, "_due", fails)
        with pytest.raises(RuntimeError, match="disk full"):
            learner.step(frames[k][1], frames[k][0])
        # rolled back with the step: neither stored nor lost
        assert not mem.detectors("cascade-opencv-xml") and not learner.cascades
        assert learner.cascades_training_ == [linked]
        monkeypatch.undo()
        learner.step(frames[k][1], frames[k][0])
        assert set(learner.cascades) == set(linked) and not learner.cascades_training_
        assert [d["group_id"] for d in mem.detectors("cascade-opencv-xml")] == sorted(linked)
        learner.finish()


def test_background_jobs_errors():
    from curiosa.parallel import BackgroundJobs

    with pytest.raises(ParameterError, match="background workers must be >= 1"):
        BackgroundJobs(0)
    with pytest.raises(ParameterError, match="cascade_workers"):
        ObjectLearner(None, cascade=True, cascade_workers=-1)


def test_a_scheduler_that_cannot_be_reached_is_refused_before_any_frame(tmp_path, frames):
    path = tmp_path / "s.mem"
    with Memory(path) as mem:
        ObjectLearner(mem, min_members=3).step(frames[0][1], frames[0][0])
    with Memory(path) as mem:
        with pytest.raises(ParameterError, match="cannot reach the dask scheduler"):
            ObjectLearner(mem, cascade=True, cascade_scheduler="tcp://127.0.0.1:9")
        assert mem.n_steps == 1  # what was learned before is still there
