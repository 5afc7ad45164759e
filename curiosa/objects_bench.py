"""``curiosa bench objects``: object learning on multi-view sequences with clutter.

Protocol (deterministic for a given seed; all choices written here)
-------------------------------------------------------------------
* **Objects.** ``n_objects`` COIL-100 objects are drawn at random and *learned*; the
  others are the *distractor* pool.
* **Backgrounds.** SOD and ECSSD photographs, shuffled, split in two disjoint halves:
  learning backgrounds and test backgrounds. Each is resized/cropped to 320 x 240.
* **Scenes.** A scene is a background with the target pasted where it overlaps least with
  the photograph's ground-truth salient object (and the other pasted objects), plus one or
  two distractor COIL objects (random views) pasted the same way. Target long side
  80–120 px, distractors 50–90 px.
* **Learning sequence.** Object after object (as a tutor would show them), views at
  0°, 20°, …, 340° (18 scenes per object) on learning backgrounds; or, with
  ``learn_views`` a multiple of 27, the 27 views that are not test views, shown in
  ``learn_views // 27`` turns, every frame a new scene (:func:`coil_learn_angles`).
* **Test set.** Held-out views 10°, 50°, …, 330° (9 per object, never seen in learning)
  on test backgrounds with distractors from the pool; plus ``n_negatives`` scenes with
  distractors only.
* **Frame size.** 320 x 240. The simulator's camera may be larger (``frame``, 4:3): the
  perception then works on the frame shrunk to 320 x 240 (``PERCEPTION_SIDE``,
  :func:`curiosa.extract_objects_scaled`), as the learning loop does, and the fragments,
  the detectors and the truth masks are in the full frame's pixels.

Measures
--------
* **Extraction** (thesis 82 %): share of learning scenes where one fragment matches the
  target with mask IoU >= 0.5; also the strict "whole, nothing else" reading: fragment
  covers >= 75 % of the object and >= 90 % of the fragment is the object.
* **Grouping** (thesis 96 %): every fragment is labelled with the pasted object it
  matches (IoU >= 0.5; else "junk"); a group's label is the majority label of its
  members; a *correct fragment of a learned object* is "in the right group" when its
  group's label is its own. Also reported: objects whose largest group reaches
  ``min_members`` (they get a detector) and groups per object.
* **Keypoint detection** (thesis 90.3 %, false positives ~0.5 %): a detector is trained
  from every group with >= ``min_members`` fragments and stands for its group's label.
  On a test scene of object o, a hit is a detection of o whose box centre lies in o's
  box. A false positive is a reported object at a place where it is not (wrong label or
  wrong place), counted per (test image, learned object) pair over the positive and
  negative test scenes. The detection rate is over all learned objects (an object without
  a detector misses all its views) and, in brackets, over those with a detector.
* **Cascade detection** (thesis 81.3 %, ``cascades=True``, full pipeline only): a
  Viola–Jones cascade for every detector group, as the learning loop trained them until
  session 18 (``cascade_groups="all"``), for each learned object's largest group
  (``"largest"``), for each learned object's largest set of linked groups (``"linked"``:
  groups whose SIFT detectors fire on each other's fragments and whose colours are close,
  :func:`curiosa.grouping.link_groups`, merged into one), or for every set of linked
  groups (``"sets"``: the loop's rule since session 21, one cascade per set of linked
  groups; no labels involved) (positives: the group's
  fragments; negatives: their source frames with the fragment painted black, other
  learning frames with everything cut from them painted black, and fragments of the
  groups of other colours). Per test frame the learning loop's rule
  (:func:`curiosa.learning.best_cascade_windows`): each cascade reports its best window
  (most neighbours) unless its colours are farther than ``CASCADE_COLOUR_MAX`` from its
  group's, and one place shows one object (of two windows, one centred in the other, the
  one whose colours are closer to its group's stays), at 3, 12 and 24 neighbours.
  Variants (:data:`CASCADE_VARIANTS`): without the colour filter ("no-filter"); without
  it and a shared place to the most windows ("by-neighbours", session 7's rule). Hits
  and false positives as for the keypoints. Also "SIFT or cascade": the union of both
  detectors' reports, where, as in the learning loop, a cascade window centred inside
  another group's keypoint detection is dropped
  (:func:`curiosa.learning.keypoints_hold_places`; "every-place": kept).
* Two pipelines: **full** (curiosa's extraction -> grouping -> detectors, unsupervised) and
  **oracle extraction** (the target's true cut-out is the only fragment: grouping and
  detectors measured free of the extraction's current quality).
* **Frame budget**: ``n_scale`` objects (50) learned from their 18 learning views
  (true cut-outs), then detection on held-out views restricted to one CPU core
  (``sched_setaffinity``, ``cv2.setNumThreads(1)``, one BLAS thread, one matching thread)
  within a 33 ms budget: ms per frame (mean, p95), share of frames within budget,
  detection rate under the budget and without it (CPU time of a full search: the least of
  ``CPU_REPEATS`` runs, the variants taking each frame in turn); for SIFT also two cheaper
  settings (fewer detections): the frame's keypoints computed on a 0.75x frame, and
  descriptors sampled one octave coarser than their keypoints
  (``train_object(coarse=True)``); for "lite" also its cheapest
  setting (the 500 strongest frame keypoints, spread over the frame), and that setting
  with FLANN's kd-trees at 16 checks instead of lite's inverted-file index.
  In budget mode, index lookups and verifications not started by the deadline are
  skipped (each object's first candidate and the first chunk of lookups excepted, see
  ``KeypointDetector(guarantee_first=True)``), so a frame overruns by at most those.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import re
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits  # a dependency of scikit-learn

from .config import resolve_config
from .detectors.keypoints import (
    KeypointDetector,
    draw_detections,
    exclusive_detections,
    train_object,
)
from .errors import DatasetError, ParameterError
from .extraction import PERCEPTION_SIDE, Fragment, extract_objects_scaled
from .grouping import FragmentGrouper, Group, grouper_for, link_groups, merge_groups
from .learning import (
    CASCADE_GROUP_FRAGMENTS,
    CASCADE_OTHER_FRAMES,
    cascade_negatives,
    check_cascade_params,
    keypoints_hold_places,
)
from .parallel import parallel_map
from .robot import Context, SimulatedWorld, object_catalogue  # pybullet loads on first use
from .robot.sim import check_frame
from .scenes import (
    Placed,
    Scene,
    coil_path,
    coil_view,
    compose,
    list_backgrounds,
    load_background,
)

LEARN_ANGLES = list(range(0, 360, 20))
TEST_ANGLES = list(range(10, 360, 40))
# COIL-100 has a view every 10°: the 27 that are not test views, for longer learning
COIL_FREE_ANGLES = [a for a in range(0, 360, 10) if a not in TEST_ANGLES]


def coil_learn_angles(learn_views: int = len(LEARN_ANGLES)) -> list[int]:
    """The learning views (degrees, in showing order) of the COIL composites for
    ``learn_views`` frames per object.

    18 (the default): 0°, 20°, …, 340°. A multiple of 27: the 27 views that are not test
    views (0°, 20°, 30°, 40°, 60°, …), in ``learn_views // 27`` turns, each frame on a
    background of its own, as a tutor showing an object again and again (COIL has no
    views between its 10° steps, so more frames repeat views in new scenes).
    """
    if learn_views == len(LEARN_ANGLES):
        return list(LEARN_ANGLES)
    n = len(COIL_FREE_ANGLES)
    if learn_views < n or learn_views % n:
        raise ParameterError(f"learn_views for the COIL composites must be {len(LEARN_ANGLES)} "
                             f"or a positive multiple of {n} (the views that are not test "
                             f"views), got {learn_views}")
    return COIL_FREE_ANGLES * (learn_views // n)


class _Views:
    def __init__(self, root):
        self.root = Path(root)
        self._cache: dict = {}

    def __call__(self, obj: int, angle: int):
        key = (obj, angle)
        if key not in self._cache:
            self._cache[key] = coil_view(coil_path(self.root, obj, angle))
        return self._cache[key]


def _scene(views, bg_pair, target, angle, pool, rng) -> Scene:
    bg, avoid = load_background(*bg_pair)
    n_d = int(rng.integers(1, 3))
    dist = [int(v) for v in rng.choice(pool, n_d, replace=False)]
    items, sizes = [], []
    if target is not None:
        items.append((target, *views(target, angle)))
        sizes.append(int(rng.integers(80, 121)))
    for d in dist:
        items.append((d, *views(d, int(rng.integers(36)) * 10)))
        sizes.append(int(rng.integers(50, 91)))
    s = compose(bg, avoid, items, rng, sizes)
    s.background = str(bg_pair[0])
    return s


def _label_fragment(frag_mask, scene: Scene) -> tuple[int, float, float, float]:
    best, best_iou, rec, prec = -1, 0.0, 0.0, 0.0
    area_f = frag_mask.sum()
    for obj in scene.objects:
        inter = np.logical_and(frag_mask, obj.mask).sum()
        if inter == 0:
            continue
        iou = inter / (area_f + obj.area - inter)
        if iou > best_iou:
            best, best_iou = obj.label, float(iou)
            rec, prec = inter / max(obj.area, 1), inter / max(area_f, 1)
    if best_iou < 0.5:
        best = -1
    return best, best_iou, float(rec), float(prec)


def _oracle_fragment(scene: Scene) -> Fragment:
    t = scene.objects[0]
    return Fragment(t.mask, t.bbox, t.area, 1.0, image=scene.image)


def _group_metrics(grouper: FragmentGrouper, labels: dict[int, list[int]], learned: set[int],
                   min_members: int) -> tuple[dict, dict[int, int]]:
    """labels: group id -> list of member labels (same order as members)."""
    major = {}
    for gid, labs in labels.items():
        major[gid] = Counter(labs).most_common(1)[0][0]
    right = total = 0
    for gid, labs in labels.items():
        for lab in labs:
            if lab in learned:
                total += 1
                right += lab == major[gid]
    big = {gid: major[gid] for gid, labs in labels.items()
           if len(labs) >= min_members and major[gid] in learned}
    per_obj = Counter(major[g] for g, labs in labels.items() if major[g] in learned)
    covered = len(set(big.values()))
    return {
        "fragments_of_learned_objects": total,
        "right_group_pct": round(100.0 * right / max(total, 1), 2),
        "groups": len(grouper),
        "groups_with_min_members": sum(len(v) >= min_members for v in labels.values()),
        "objects_with_detector_group": covered,
        "mean_groups_per_object": round(float(np.mean(list(per_obj.values()))), 2)
        if per_obj else 0.0,
    }, big


def _train_detectors(grouper, big: dict[int, int], method: str) -> tuple[KeypointDetector,
                                                                         dict[int, int]]:
    det = KeypointDetector(method, budget_ms=None, threads=2)
    gid_obj = {}
    for gid, obj in big.items():
        g = grouper.group(gid)
        m = train_object(gid, [x.crop for x in g.members], [x.mask for x in g.members],
                         method=method)
        if m.templates:
            det.add(m)
            gid_obj[gid] = obj
    return det, gid_obj


TEXTURED_KEYPOINTS = 50  # mean keypoints per template of a "textured" object
CPU_REPEATS = 2  # full searches per frame and variant in the frame-budget test (least kept)
#: Stricter RANSAC inlier counts read off each keypoint run's recorded detections (the
#: detector's default is DEFAULT_MIN_INLIERS): larger frames hold more chance matches.
INLIER_SWEEP = (5, 6, 8)


def _evaluate(det: KeypointDetector | None, gid_obj: dict[int, int], tests,
              learned: list[int], budget_ms=None, detections=None, times=None,
              record: list | None = None) -> dict:
    """Detection measures of ``det`` on ``tests``; with ``detections`` (and ``times``, ms),
    those of an earlier run, one list per test, instead of running it (``det`` may then be
    None: no texture figures). ``record`` receives each test's detections."""
    hits = Counter()
    fp = 0
    n_pos = Counter()
    ms = []
    detectable = set(gid_obj.values())
    for i, (s, target) in enumerate(tests):
        if detections is None:
            ds = det.detect(s.image, budget_ms=budget_ms)
            ms.append(det.last_stats.ms)
        else:
            ds = detections[i]
            ms.append(times[i] if times is not None else 0.0)
        if record is not None:
            record.append(list(ds))
        if target is not None:
            n_pos[target] += 1
        got = set()
        for d in ds:
            obj = gid_obj.get(d.label)
            cx, cy = d.center
            ok = False
            if obj == target and target is not None:
                x, y, w, h = s.objects[0].bbox
                ok = x <= cx <= x + w and y <= cy <= y + h
            if ok:
                got.add(obj)
            else:
                fp += 1
        for o in got:
            hits[o] += 1
    texture: dict[int, float] = {}
    for gid, obj in gid_obj.items() if det is not None else ():
        m = det.models.get(gid)
        if m is not None and m.templates:
            texture[obj] = max(texture.get(obj, 0.0), m.n_keypoints / len(m.templates))
    textured = {o for o, v in texture.items() if v >= TEXTURED_KEYPOINTS}
    n_imgs = len(tests)
    pos_textured = sum(v for o, v in n_pos.items() if o in textured)
    pos_total = sum(n_pos.values())
    pos_detectable = sum(v for o, v in n_pos.items() if o in detectable)
    return {
        "detection_pct": round(100.0 * sum(hits.values()) / max(pos_total, 1), 2),
        "detection_pct_objects_with_detector": round(
            100.0 * sum(hits.values()) / max(pos_detectable, 1), 2),
        "detection_pct_textured_objects": round(
            100.0 * sum(hits[o] for o in textured) / max(pos_textured, 1), 2),
        "textured_objects": len(textured),
        "false_positive_pct": round(100.0 * fp / max(n_imgs * max(len(detectable), 1), 1), 3),
        "false_positives": fp,
        "test_images": n_imgs,
        "objects_with_detector": len(detectable),
        "ms_per_frame_mean": round(float(np.mean(ms)), 1) if ms else 0.0,
        "ms_per_frame_p95": round(float(np.percentile(ms, 95)), 1) if ms else 0.0,
        "per_object_hits": {str(o): f"{hits[o]}/{n_pos[o]}" for o in learned},
    }


def _evaluate_exclusive(det: KeypointDetector, gid_obj: dict[int, int], tests,
                        learned: list[int], record: list) -> dict:
    """:func:`_evaluate` of ``det`` as it is (with its ``exclusive`` rule), and under
    ``"without_exclusive"`` the same measures with every detection kept. Both come from
    one pass over the tests (the rule applied to the recorded detections afterwards), so
    they differ by the rule alone, not by RANSAC's draws. ``record`` receives the
    detections the rule keeps."""
    share = det.exclusive
    if share is None:
        return _evaluate(det, gid_obj, tests, learned, record=record)
    raw: list = []
    det.exclusive = None
    try:
        every = _evaluate(det, gid_obj, tests, learned, record=raw)
    finally:
        det.exclusive = share
    record.extend(exclusive_detections(ds, share) for ds in raw)
    out = _evaluate(det, gid_obj, tests, learned, detections=record)
    out["ms_per_frame_mean"] = every["ms_per_frame_mean"]
    out["ms_per_frame_p95"] = every["ms_per_frame_p95"]
    out["exclusive"] = share
    out["without_exclusive"] = {k: every[k] for k in (
        "detection_pct", "false_positive_pct", "false_positives")}
    return out


def _inlier_sweep(gid_obj: dict[int, int], tests, learned: list[int], record: list) -> dict:
    """Detection and false positives when a detection needs at least k RANSAC inliers
    (:data:`INLIER_SWEEP`), from one run's detections (each object's best detection
    per frame, so a stricter detector keeps the same ones, up to RANSAC's draws)."""
    out = {}
    for k in INLIER_SWEEP:
        dets = [[d for d in ds if d.inliers >= k] for ds in record]
        r = _evaluate(None, gid_obj, tests, learned, detections=dets)
        out[str(k)] = {"detection_pct": r["detection_pct"],
                       "false_positive_pct": r["false_positive_pct"]}
    return out


#: Cascade training of ``run_objects_bench(cascades=True)``: the learning loop's
#: parameters (:data:`curiosa.learning.LOOP_CASCADE_PARAMS`) with a cap of 20 stages
#: instead of its 16 stages or 90 s, so that a run does not depend on the machine's load.
BENCH_CASCADE_PARAMS: dict = {"max_training_time": None, "n_stages": 20}
CASCADE_NEIGHBOURS = (3, 12, 24)  # detectMultiScale's default; cascade.md's thesis point; stricter


def _train_group_cascade(job) -> tuple[str, dict]:
    """One group's cascade (a dask task): its OpenCV XML and a training report."""
    from .detectors.cascade import train_cascade

    gid, crops, masks, negatives, kw = job
    tr = train_cascade(crops, masks, negatives, random_state=gid, **kw)
    return tr.to_xml_string(), {
        "stages": len(tr.stages_), "weak": sum(len(st) for st, _ in tr.stages_),
        "training_s": round(tr.training_time_, 1), "negative_frames": len(negatives)}


def _group_cascades(grouper, big: dict[int, int], learn_scenes, params: dict,
                    progress: bool, other_frames: int | None = None, workers: int | None = 0,
                    scheduler: str | None = None) -> tuple[dict, dict]:
    """A Viola–Jones cascade for every detector group. Positives: the group's fragments,
    augmented. Negatives: the source frames of its fragments with the fragment's box
    painted black (the thesis's choice); up to ``other_frames`` of the other learning
    frames (evenly spaced) with *every* fragment cut from them painted black, since an
    unlabelled frame may show the object and only what was cut out can be removed; and
    the fragments of the other groups whose chromaticity differs from this one's
    (:func:`curiosa.learning.other_object_groups`): the other objects
    (:func:`curiosa.learning.cascade_negatives`, as in the learning loop).
    The groups are trained in parallel on ``workers`` local dask processes (0: in this
    process) or on the cluster at ``scheduler``.
    Returns ``{gid: cv2.CascadeClassifier}``, a training report and ``{gid: XML}``."""
    from .learning import LOOP_CASCADE_PARAMS, load_cascade

    if other_frames is None:
        other_frames = CASCADE_OTHER_FRAMES
    kw = {**LOOP_CASCADE_PARAMS, **params, "progress": False}
    scenes = {f"learn{k}": s for k, (s, _t) in enumerate(learn_scenes)}
    cut: dict[str, list] = {}
    for g in grouper.groups_:
        for m in g.members:
            cut.setdefault(m.image_id, []).append(m.bbox)

    def blacked(image_id, boxes):
        img = scenes[image_id].image.copy()
        for x, y, w, h in boxes:
            img[y : y + h, x : x + w] = 0
        return img

    def job(gid: int) -> tuple:
        g = grouper.group(gid)
        rest = [i for i in scenes if i not in g.image_ids]
        pick = (np.linspace(0, len(rest) - 1, min(other_frames, len(rest))).astype(int)
                if other_frames and rest else [])
        negatives = cascade_negatives(
            [blacked(m.image_id, [m.bbox]) for m in g.members],
            [blacked(rest[i], cut.get(rest[i], [])) for i in pick], g, grouper.groups_,
            lambda h: [m.crop for m in h.members[:CASCADE_GROUP_FRAGMENTS]],
            max_distance=grouper.t_chroma)
        return gid, [m.crop for m in g.members], [m.mask for m in g.members], negatives, kw

    # each job's negatives (up to ~150 MB of 640 x 480 frames) are made just before it is
    # sent: all 53 of a seed's sets at once took 17.6 GB and were killed for memory
    gids = sorted(big)
    trained = parallel_map(_train_group_cascade, gids, workers=workers, scheduler=scheduler,
                           desc="training cascades", progress=progress, scatter=True,
                           prepare=job)
    cascades, report, xmls = {}, {}, {}
    for gid, (xml, rep) in zip(gids, trained, strict=True):
        cascades[gid] = load_cascade(xml)
        report[gid] = rep
        xmls[gid] = xml
    return cascades, report, xmls


#: The variants of the cascades' detection rule the bench reports: the learning loop's
#: rule (key ""; windows whose colours are farther than CASCADE_COLOUR_MAX from their
#: group's dropped, a shared place to the better colour); the same without the colour
#: filter ("no-filter"); and session 7's rule, no filter and a shared place to the most
#: windows ("by-neighbours").
CASCADE_VARIANTS = ("", "no-filter", "by-neighbours")
#: The colour threshold of the bench's plain rows: the loop's default until session 18
#: (since: 0.3 and 12 stages, the rows ``cascade-<k>-s12-c0.3``), kept so that the rows
#: compare across sessions.
CASCADE_COLOUR_MAX = 0.6

#: Stricter colour thresholds of the loop's rule the bench also reports (variant
#: ``c<d>``), and the stage counts each trained cascade is also cut to
#: (:func:`curiosa.detectors.cascade.truncate_cascade`; variant ``s<n>``, with every
#: colour threshold): one training gives these operating points. A cascade's later
#: stages reject held-out views of the object along with the clutter; the colour filter
#: is a cheaper way to reject the clutter.
CASCADE_COLOUR_POINTS = (0.3, 0.4)
CASCADE_STAGE_POINTS = (12, 16)
#: One-way colour comparisons the bench also reports (variant ``w<s>-c<d>``, also on the
#: cut cascades): ``best_cascade_windows(colour_share=s, max_colour_distance=d)``, the
#: object filling only ``s`` of its window (session 18, chosen on seed 1).
CASCADE_SHARE_POINTS = ((0.7, 0.2),)
# The loop's rule (its stage count, these one-way colours) is also run with each cascade
# searching only windows of curiosa.learning.CASCADE_SIZE_RANGE times the sizes its
# fragments filled, in a timed pass of its own (variant ``s<n>-w<s>-c<d>-r<low>x<high>``),
# and so with the colours compared over the box the object fills in the window (``...-o``,
# curiosa.learning.cascade_colour_box; the loop's default since session 19).


def _variant_rule(variant: str) -> tuple[bool, float | None, float | None, bool]:
    """(settle a shared place by colour, largest colour distance or None, one-way colour
    share or None, colours over the object's box) of a variant of the cascades' rule:
    ``""``, ``"no-filter"``, ``"by-neighbours"``, or ``[s<n>-][w<s>-]c<d>[-r<a>x<b>][-o]``
    and ``s<n>``. ``r<a>x<b>`` (window sizes) changes the raw windows, not the rule."""
    if variant == "by-neighbours":
        return False, None, None, False
    if variant == "no-filter":
        return True, None, None, False
    parts = variant.split("-")
    colours = [float(p[1:]) for p in parts if p.startswith("c")]
    shares = [float(p[1:]) for p in parts if p.startswith("w")]
    return (True, colours[0] if colours else CASCADE_COLOUR_MAX,
            shares[0] if shares else None, "o" in parts)


#: Which detector groups get a cascade: every one, as the learning loop did until
#: session 18 (without links); each learned object's largest (the bench's choice until
#: session 9; it needs the labels); each learned object's largest set of linked groups
#: (:func:`_linked_groups`; the choice of one set per object needs the labels, the
#: linking does not); or every set of linked groups (the learning loop's rule since
#: session 21: no labels at all).
CASCADE_GROUPS = ("all", "largest", "linked", "sets")


class _MergedGroups:
    """A grouper's groups with some merged (what :func:`_group_cascades` reads: ``groups_``,
    ``group(gid)`` and ``t_chroma``): the merged groups' parts are gone, so that none of
    them is taken for another object's."""

    def __init__(self, grouper, merged: list[Group], parts: list[list[int]]):
        gone = {g for p in parts for g in p}
        self.groups_ = [g for g in grouper.groups_ if g.id not in gone] + list(merged)
        self._by_id = {g.id: g for g in self.groups_}
        self.t_chroma = grouper.t_chroma

    def group(self, gid: int) -> Group:
        return self._by_id[gid]


def _linked_groups(grouper, big: dict[int, int], detector: KeypointDetector,
                   every_set: bool = False) -> tuple[_MergedGroups, dict[int, int], dict]:
    """Each learned object's largest set of linked detector groups, merged into one group
    (:func:`curiosa.grouping.link_groups` over the detector groups, ``detector`` holding
    their keypoint models). A set's object is the one most of its fragments show (by the
    groups' majority labels); each object gets the set with the most of its fragments,
    which takes the id of that object's largest group in it (so the cascade's label
    names the object, as the keypoint detections' labels do). ``every_set``: every set is
    merged and kept, each under the id of its object's largest group in it (the learning
    loop's rule, where an object's views that fall into unlinked groups get cascades of
    their own).
    Returns the groups with the chosen sets merged, ``{merged id: object}`` and a report
    (fragments per object in its largest group and in its set; sets holding groups of
    several objects)."""
    exclusive, detector.exclusive = detector.exclusive, None  # every group at one place
    try:
        comps = link_groups([grouper.group(g) for g in sorted(big)],
                            lambda crop, gid: [d.label for d in detector.detect(
                                crop, budget_ms=None, exclude=[gid])])
    finally:
        detector.exclusive = exclusive
    size = {g: len(grouper.group(g)) for g in big}
    best: dict[int, tuple[int, list[int]]] = {}  # object -> (its fragments, set)
    kept: list[tuple[int, list[int]]] = []  # (object, set) of every set merged
    for c in comps:
        per_obj = Counter()
        for g in c:
            per_obj[big[g]] += size[g]
        obj, n = per_obj.most_common(1)[0]
        kept.append((obj, c))
        if n > best.get(obj, (0, []))[0]:
            best[obj] = (n, c)
    if not every_set:
        kept = [(obj, c) for obj, (_n, c) in sorted(best.items())]
    merged, parts, chosen = [], [], {}
    for obj, c in kept:
        rep = max((g for g in c if big[g] == obj), key=lambda g: (size[g], -g))
        merged.append(merge_groups([grouper.group(g) for g in c], rep))
        parts.append(c)
        chosen[rep] = obj
    largest = Counter()
    for g, obj in big.items():
        largest[obj] = max(largest[obj], size[g])
    report = {
        "linked_sets": len(comps),
        "sets_of_several_objects": sum(len({big[g] for g in c}) > 1 for c in comps),
        "fragments_per_object": {str(obj): {"largest_group": largest[obj],
                                            "linked_set": best[obj][0],
                                            "groups": len(best[obj][1])}
                                 for obj in sorted(best)},
    }
    return _MergedGroups(grouper, merged, parts), chosen, report


def _cascade_detections(cascades: dict, tests, chroma: dict, neighbours=CASCADE_NEIGHBOURS,
                        variants=CASCADE_VARIANTS, sides: dict | None = None,
                        aspects: dict | None = None):
    """The cascade detections per test frame (:func:`curiosa.learning.best_cascade_windows`)
    for every neighbour threshold and variant (:data:`CASCADE_VARIANTS`): keys ``(k,
    variant)``. ``chroma``: {gid: chromaticity histogram}; ``sides``: the window sides
    each cascade searches (:func:`curiosa.learning.raw_cascade_windows`); ``aspects``:
    each group's shape, for the variants ending in ``-o``. Returns the
    detections per key and test, and the ms per frame of all cascades and the loop's
    rule (the first variant at the first threshold)."""
    from .learning import best_cascade_windows, raw_cascade_windows

    keys = [(k, v) for v in variants for k in neighbours]
    out: dict = {key: [] for key in keys}
    ms = []
    for s, _target in tests:
        t0 = time.perf_counter()  # all cascades and the rule of keys[0]
        raw = raw_cascade_windows(cascades, s.image, sides)
        for i, (k, v) in enumerate(keys):
            by_colour, max_colour, share, box = _variant_rule(v)
            colour = dict(image=s.image, chroma=chroma) if by_colour else {}
            out[(k, v)].append(best_cascade_windows(raw, k, **colour,
                                                    max_colour_distance=max_colour,
                                                    colour_share=share,
                                                    aspects=aspects if box else None))
            if i == 0:
                ms.append((time.perf_counter() - t0) * 1000.0)
    return out, ms


def _cascade_measures(grouper, big, learn_scenes, tests, learned, params, keypoint_runs,
                      progress, groups: str = "all", workers: int | None = 0,
                      scheduler: str | None = None,
                      detector: KeypointDetector | None = None) -> tuple[dict, list]:
    """The cascades' detection measures (``cascade-<k>[-<variant>]`` for each neighbour
    threshold and rule variant) and those of keypoints or cascade together
    (``<method>+cascade-<k>...``), and the detections per test of the loop's rule at the
    first (loosest) threshold, for the gallery. A cascade for every detector group, as
    the learning loop trains them (``groups="all"``), or only for each learned object's
    largest group (``"largest"``; training is slow: about 1.5 minutes per cascade on one
    core of this machine), or for each learned object's largest set of linked groups
    (``"linked"``, :func:`_linked_groups`; ``detector``: the keypoint detector of the
    detector groups). Variants (:data:`CASCADE_VARIANTS`, the stricter colours of
    :data:`CASCADE_COLOUR_POINTS` and the stage counts of :data:`CASCADE_STAGE_POINTS`)
    come from the same trained cascades."""
    from .detectors.cascade import truncate_cascade
    from .learning import (
        CASCADE_SIZE_RANGE,
        CASCADE_STAGES,
        cascade_window_sides,
        fragment_aspect,
        load_cascade,
    )

    t0 = time.perf_counter()
    if groups == "largest":
        largest: dict[int, int] = {}  # object -> its largest detector group
        for gid, obj in big.items():
            if obj not in largest or len(grouper.group(gid)) > len(grouper.group(largest[obj])):
                largest[obj] = gid
        big = {gid: obj for obj, gid in largest.items()}
    links = None
    if groups in ("linked", "sets"):
        if detector is None:
            raise ParameterError(f"cascade_groups={groups!r} needs the keypoint detector")
        grouper, big, links = _linked_groups(grouper, big, detector,
                                             every_set=groups == "sets")
    cascades, report, xmls = _group_cascades(grouper, big, learn_scenes, params, progress,
                                             workers=workers, scheduler=scheduler)
    train_s = time.perf_counter() - t0
    gid_obj = {gid: big[gid] for gid in cascades}
    chroma = {g: grouper.group(g).chroma for g in cascades}
    colours = tuple(f"c{c}" for c in CASCADE_COLOUR_POINTS) + tuple(
        f"w{s}-c{c}" for s, c in CASCADE_SHARE_POINTS)
    per_k, ms = _cascade_detections(cascades, tests, chroma=chroma,
                                    variants=CASCADE_VARIANTS + colours)
    ms_of = dict.fromkeys(per_k, ms)  # each row's ms per frame: its own cascades'
    for n in CASCADE_STAGE_POINTS:  # the same cascades cut to their first n stages
        if all(v["stages"] <= n for v in report.values()):
            continue
        cut = {g: load_cascade(truncate_cascade(x, n)) for g, x in xmls.items()}
        per_n, ms_n = _cascade_detections(cut, tests, chroma=chroma,
                                          variants=("",) + colours)
        for (k, v), d in per_n.items():
            key = (k, f"s{n}-{v}" if v else f"s{n}")
            per_k[key], ms_of[key] = d, ms_n
    # the loop's rule, each cascade searching only the window sizes of its fragments,
    # colours over the window or over the box its object fills there
    n, (lo, hi) = CASCADE_STAGES, CASCADE_SIZE_RANGE
    cut = {g: load_cascade(truncate_cascade(x, n)) for g, x in xmls.items()}
    boxes = {g: [m.bbox for m in grouper.group(g).members] for g in cut}
    sides = {g: cascade_window_sides(b, CASCADE_SIZE_RANGE, params.get("margin", 0.08))
             for g, b in boxes.items()}
    aspects = {g: fragment_aspect(b) for g, b in boxes.items()}
    per_r, ms_r = _cascade_detections(cut, tests, chroma=chroma, variants=tuple(
        f"w{s}-c{c}-r{lo:g}x{hi:g}{o}" for s, c in CASCADE_SHARE_POINTS for o in ("", "-o")),
        sides=sides, aspects=aspects)
    for (k, v), d in per_r.items():
        key = (k, f"s{n}-{v}")
        per_k[key], ms_of[key] = d, ms_r
    res: dict = {}
    for (k, variant), dets in per_k.items():
        r = _evaluate(None, gid_obj, tests, learned, detections=dets, times=ms_of[(k, variant)])
        r["training_s_total"] = round(train_s, 1)  # wall clock, all workers
        r["training_s_sum"] = round(sum(v["training_s"] for v in report.values()), 1)
        r["cascade_groups"] = groups
        if links is not None:
            r["links"] = links
        r["training"] = {str(g): v for g, v in report.items()}
        k = f"{k}-{variant}" if variant else k
        res[f"cascade-{k}"] = r
        for method, (kp_gid_obj, kp_dets) in keypoint_runs.items():
            # the loop's rule: a keypoint detection holds its place against the cascades
            # of other groups (cascade labels are group ids too, so the two sets share
            # one label space); "-every-place" keeps every cascade detection
            both = [a + keypoints_hold_places(b, a) for a, b in zip(kp_dets, dets,
                                                                    strict=True)]
            res[f"{method}+cascade-{k}"] = _evaluate(None, {**kp_gid_obj, **gid_obj}, tests,
                                                     learned, detections=both)
            if variant:
                continue
            every = [a + b for a, b in zip(kp_dets, dets, strict=True)]
            res[f"{method}+cascade-{k}-every-place"] = _evaluate(
                None, {**kp_gid_obj, **gid_obj}, tests, learned, detections=every)
            # stricter keypoints beside the cascades (the run's own detections, as in
            # :func:`_inlier_sweep`): the false positives of both add up
            for n in INLIER_SWEEP:
                both = [[d for d in a if d.inliers >= n]
                        + keypoints_hold_places(b, [d for d in a if d.inliers >= n])
                        for a, b in zip(kp_dets, dets, strict=True)]
                res[f"{method}-i{n}+cascade-{k}"] = _evaluate(
                    None, {**kp_gid_obj, **gid_obj}, tests, learned, detections=both)
    return res, per_k[(CASCADE_NEIGHBOURS[0], "")]


def _run_pipeline(kind, learn_scenes, tests, learned, views, config, p, min_members,
                  methods, progress, cascade_params: dict | None = None,
                  cascade_kw: dict | None = None, grouping: dict | None = None):
    grouper = FragmentGrouper(**(grouping or {}))
    labels: dict[int, list[int]] = {}
    ok = strict = 0
    ms, cpu_ms = [], []
    it = learn_scenes
    if progress:
        from tqdm import tqdm

        it = tqdm(learn_scenes, desc=f"learning ({kind})", unit="frame", leave=False)
    for k, (s, _target) in enumerate(it):
        t0, c0 = time.perf_counter(), time.process_time()
        frags = extract_objects_scaled(s.image, p, config=config, max_side=PERCEPTION_SIDE
                                       ) if kind == "full" else [
            _oracle_fragment(s)]
        gids = grouper.partial_fit(frags, f"learn{k}")
        ms.append((time.perf_counter() - t0) * 1000.0)
        cpu_ms.append((time.process_time() - c0) * 1000.0)  # a shared machine's load aside
        best_iou, best_strict = 0.0, False
        for f, gid in zip(frags, gids, strict=True):
            lab, iou, rec, prec = _label_fragment(f.mask, s)
            labels.setdefault(gid, []).append(lab)
            if lab == s.objects[0].label:
                best_iou = max(best_iou, iou)
                best_strict |= rec >= 0.75 and prec >= 0.9
        ok += best_iou >= 0.5
        strict += best_strict
    res = {
        "extraction_iou50_pct": round(100.0 * ok / len(learn_scenes), 2),
        "extraction_whole_nothing_else_pct": round(100.0 * strict / len(learn_scenes), 2),
        "ms_per_frame_extract_and_group": round(float(np.mean(ms)), 1),
        "cpu_ms_per_frame_extract_and_group": round(float(np.mean(cpu_ms)), 1),
    }
    gm, big = _group_metrics(grouper, labels, set(learned), min_members)
    res["grouping"] = gm
    res["detectors"] = {}
    dets = {}
    kp_runs = {}
    for method in methods:
        det, gid_obj = _train_detectors(grouper, big, method)
        rec: list = []
        res["detectors"][method] = _evaluate_exclusive(det, gid_obj, tests, learned, rec)
        res["detectors"][method]["by_min_inliers"] = _inlier_sweep(gid_obj, tests, learned,
                                                                  rec)
        dets[method] = (det, gid_obj)
        kp_runs[method] = (gid_obj, rec)
    shown = None
    if cascade_params is not None:
        res["cascades"], shown = _cascade_measures(
            grouper, big, learn_scenes, tests, learned, cascade_params,
            {methods[0]: kp_runs[methods[0]]}, progress, **(cascade_kw or {}),
            detector=dets[methods[0]][0])
    return res, grouper, labels, dets, shown


def _one_core():
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return cpus
    except (AttributeError, OSError):
        return None


def _scale_test(views, n_scale, pool_objs, bg_test, rng, methods, progress) -> dict:
    objs = [int(v) for v in rng.choice(np.arange(1, 101), n_scale, replace=False)]
    rest = [o for o in range(1, 101) if o not in objs] or objs
    tests = []
    for o in objs:
        a = int(rng.choice(TEST_ANGLES))
        tests.append((_scene(views, bg_test[int(rng.integers(len(bg_test)))], o, a, rest, rng),
                      o))
    out = {"objects": n_scale, "test_images": len(tests), "budget_ms": 33.0}
    old_threads = cv2.getNumThreads()
    cpus = _one_core()
    cv2.setNumThreads(1)
    # numpy's BLAS too ("lite" multiplies small matrices): its threads, started before the
    # process was pinned, would otherwise spin against each other on the one core (2x the
    # CPU time of "lite" measured that way)
    blas = threadpool_limits(limits=1, user_api="blas")
    # (name, method, detector options, training options)
    variants = [(m, m, {}, {}) for m in methods]
    if "sift" in methods:  # cheaper settings: fewer detections for less CPU
        at = methods.index("sift") + 1
        variants[at:at] = [
            ("sift, frame x0.75", "sift", {"frame_scale": 0.75}, {}),  # 0.75x frame
            ("sift, coarse descriptors", "sift", {}, {"coarse": True}),  # sampled 1 octave up
        ]
    if "lite" in methods:  # the 500 strongest frame keypoints (spread); also with FLANN
        at = [v[0] for v in variants].index("lite") + 1
        variants[at:at] = [("lite, 500 keypoints", "lite", {"frame_features": 500}, {}),
                           ("lite, 500 keypoints, FLANN 16 checks", "lite",
                            {"frame_features": 500, "checks": 16, "index": "flann"}, {})]
    out["variants"] = [name for name, _, _, _ in variants]
    try:
        dets = {}
        for name, method, kw, train_kw in variants:
            det = KeypointDetector(method, budget_ms=33.0, threads=1, **kw)
            for o in objs:
                pairs = [views(o, a) for a in LEARN_ANGLES]
                det.add(train_object(o, [c for c, _ in pairs], [m for _, m in pairs],
                                     method=method, **train_kw))
            det.detect(tests[0][0].image)  # warm-up (index build)
            dets[name] = det
        gid_obj = {o: o for o in objs}
        # Round robin: each frame goes through every variant in turn, so that all of them
        # see the same load from whatever else the machine runs; a full search's CPU time
        # is the least of CPU_REPEATS runs (interference only ever adds time).
        budget = {n: ([], []) for n in dets}
        free = {n: [] for n in dets}
        cpu = {n: [np.inf] * len(tests) for n in dets}
        for rep in range(CPU_REPEATS):
            for i, (s, _) in enumerate(tests):
                for name, det in dets.items():
                    if rep == 0:
                        budget[name][0].append(det.detect(s.image, budget_ms=33.0))
                        budget[name][1].append(det.last_stats.ms)
                    ds = det.detect(s.image, budget_ms=None)
                    cpu[name][i] = min(cpu[name][i], det.last_stats.cpu_ms)
                    if rep == 0:
                        free[name].append(ds)
        for name, det in dets.items():
            ms, c = budget[name][1], cpu[name]
            b = _evaluate(det, gid_obj, tests, objs, detections=budget[name][0], times=ms)
            f = _evaluate(det, gid_obj, tests, objs, detections=free[name])
            out[name] = {
                "templates": sum(len(m.templates) for m in det.models.values()),
                "cpu_ms_per_frame_full_search_mean": round(float(np.mean(c)), 1),
                "cpu_ms_per_frame_full_search_p95": round(float(np.percentile(c, 95)), 1),
                "frames_full_search_within_33ms_cpu_pct": round(
                    100.0 * sum(v <= 33.0 for v in c) / len(tests), 1),
                "ms_per_frame_mean": round(float(np.mean(ms)), 1),
                "ms_per_frame_p95": round(float(np.percentile(ms, 95)), 1),
                "frames_within_budget_pct": round(
                    100.0 * sum(v <= 33.0 + 1.0 for v in ms) / len(tests), 1),
                "detection_pct_33ms": b["detection_pct"],
                "false_positive_pct_33ms": b["false_positive_pct"],
                "detection_pct_no_budget": f["detection_pct"],
                "false_positive_pct_no_budget": f["false_positive_pct"],
            }
            det.close()
    finally:
        blas.restore_original_limits()
        cv2.setNumThreads(old_threads)
        if cpus:
            os.sched_setaffinity(0, set(cpus))
    return out


def _gallery(path: Path, grouper, labels, det_pair, tests, n_groups=8, per_group=10,
             title: str = "", shown: list | None = None):
    """The largest groups' fragments above detections on six test frames: those of the
    keypoint detector ``det_pair[0]``, or with ``shown`` (cascade detections per test)
    those boxes."""
    rows = []
    big = sorted(grouper.groups_, key=len, reverse=True)[:n_groups]
    cell = 64
    for g in big:
        row = np.zeros((cell, cell * per_group, 3), np.uint8)
        step = max(1, len(g.members) // per_group)
        for k, m in enumerate(g.members[::step][:per_group]):
            c = m.crop.copy()
            c[~m.mask] = 0
            s = cell / max(c.shape[:2])
            c = cv2.resize(c, (max(1, int(c.shape[1] * s)), max(1, int(c.shape[0] * s))))
            row[: c.shape[0], k * cell : k * cell + c.shape[1]] = c
        rows.append(row)
    panel = np.vstack(rows) if rows else np.zeros((cell, cell * per_group, 3), np.uint8)
    shots = []
    step = max(1, len(tests) // 6)
    picks = list(range(0, len(tests), step))[:6]
    if shown is not None:  # four frames with detections (when there are), two without
        hit = [i for i in range(len(tests)) if shown[i]]
        miss = [i for i in range(len(tests)) if not shown[i]]
        hit = [hit[j] for j in np.linspace(0, len(hit) - 1, min(4, len(hit))).astype(int)] \
            if hit else []
        miss = [miss[j] for j in np.linspace(0, len(miss) - 1, min(6 - len(hit), len(miss))
                                             ).astype(int)] if miss else []
        picks = sorted(hit + miss)
    for i in picks:
        s = tests[i][0]
        if shown is None:
            img = draw_detections(s.image, det_pair[0].detect(s.image, budget_ms=None))
        else:
            img = np.ascontiguousarray(s.image.copy())
            for d in shown[i]:
                x, y, w, h = d.bbox
                cv2.rectangle(img, (x, y), (x + w, y + h), (255, 160, 0), 2, cv2.LINE_AA)
                cv2.putText(img, f"#{d.label} ({d.neighbours})", (x + 2, max(y - 3, 10)),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 160, 0), 1, cv2.LINE_AA)
        shots.append(cv2.resize(img, (320, 240)))
    while len(shots) < 6:
        shots.append(np.zeros((240, 320, 3), np.uint8))
    det_panel = np.vstack([np.hstack(shots[:3]), np.hstack(shots[3:])])
    w = max(panel.shape[1], det_panel.shape[1])
    pad = lambda a: np.pad(a, ((0, 0), (0, w - a.shape[1]), (0, 0)))  # noqa: E731
    head = np.full((22, w, 3), 255, np.uint8)
    cv2.putText(head, title, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    img = np.vstack([head, pad(panel), np.full((8, w, 3), 255, np.uint8), pad(det_panel)])
    cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))


def bench_scenes(coil, backgrounds, n_objects: int = 20, seed: int = 0,
                 n_negatives: int = 100, learn_views: int = len(LEARN_ANGLES)) -> tuple:
    """The scenes of the benchmark (see the module docstring), the same for a seed;
    ``learn_views`` learning scenes per object (:func:`coil_learn_angles`).

    Returns
    -------
    views : callable
        ``views(obj, angle)`` -> (crop, mask) of a COIL view (cached).
    learned, pool : list of int
        The learned objects (in learning order) and the distractor pool.
    learn_scenes, tests : list of (Scene, int or None)
        Learning scenes and test scenes with their target (None: no learned object).
    bg_test : list
        The test backgrounds.
    """
    angles = coil_learn_angles(learn_views)
    rng = np.random.default_rng(seed)
    views = _Views(coil)
    bgs = []
    for root in backgrounds:
        bgs.extend(list_backgrounds(root))
    order = rng.permutation(len(bgs))
    bgs = [bgs[i] for i in order]
    bg_learn, bg_test = bgs[: len(bgs) // 2], bgs[len(bgs) // 2 :]
    all_objs = rng.permutation(np.arange(1, 101))
    learned = [int(v) for v in all_objs[:n_objects]]
    pool = [int(v) for v in all_objs[n_objects:]]
    learn_scenes, tests = [], []
    for o in learned:
        for a in angles:
            learn_scenes.append((_scene(views, bg_learn[int(rng.integers(len(bg_learn)))], o,
                                        a, pool, rng), o))
    for o in learned:
        for a in TEST_ANGLES:
            tests.append((_scene(views, bg_test[int(rng.integers(len(bg_test)))], o, a, pool,
                                 rng), o))
    for _ in range(n_negatives):
        tests.append((_scene(views, bg_test[int(rng.integers(len(bg_test)))], None, 0, pool,
                             rng), None))
    return views, learned, pool, learn_scenes, tests, bg_test


SIM_TABLE_COLORS = ((0.6, 0.45, 0.3), (0.75, 0.72, 0.68), (0.35, 0.35, 0.38),
                    (0.5, 0.3, 0.2), (0.85, 0.85, 0.82), (0.3, 0.4, 0.55))
SIM_FLOOR_COLORS = ((0.55, 0.5, 0.45), (0.3, 0.3, 0.32), (0.6, 0.2, 0.15), (0.4, 0.45, 0.5))


SIM_ROOMS = 12  # visual contexts per split (learning / test): rooms the robot lives in


def _sim_rooms(walls: list[str], n: int, rng: np.random.Generator) -> list:
    """``n`` rooms: 10 wall photographs each, a table and floor colour, and in a third of
    them a photograph laid on the table as a cloth (clutter under the objects, not only
    behind them)."""
    rooms = []
    for _ in range(n):
        k = rng.choice(len(walls), min(11, len(walls)), replace=False)
        rooms.append(Context(
            walls=tuple(walls[int(i)] for i in k[:10]),
            floor_color=SIM_FLOOR_COLORS[int(rng.integers(len(SIM_FLOOR_COLORS)))],
            table_color=SIM_TABLE_COLORS[int(rng.integers(len(SIM_TABLE_COLORS)))],
            table_texture=walls[int(k[-1])] if rng.random() < 1 / 3 else None))
    return rooms


def _sim_context(rooms: list, rng: np.random.Generator):
    """One of ``rooms``, under a light of random direction and strength."""
    light = (float(rng.uniform(-1, 1)), float(rng.uniform(-1.5, 0.5)),
             float(rng.uniform(1.0, 2.5)))
    return dataclasses.replace(rooms[int(rng.integers(len(rooms)))], light_direction=light,
                               ambient=float(rng.uniform(0.45, 0.7)),
                               diffuse=float(rng.uniform(0.3, 0.5)))


SIM_SESSIONS = 3  # tutor sessions per learned object: each one room, light and spot


def _sim_setup(target, pool, rooms, rng) -> dict:
    """A random arrangement: room and light, the target's place on the table, the
    viewpoint, and 1–2 objects of ``pool`` beside the target (1–3 when there is none)."""
    tx, ty = float(rng.uniform(-0.25, 0.25)), float(rng.uniform(0.0, 0.35))
    az = float(rng.uniform(-0.7, 0.7))
    n_d = int(rng.integers(1, 3)) if target is not None else int(rng.integers(1, 4))
    n_d = min(n_d, len(pool))
    side = np.array([math.cos(az), math.sin(az)])  # across the line of sight
    depth = np.array([-math.sin(az), math.cos(az)])  # away from the camera
    signs = rng.permutation([-1.0, 1.0, 0.0])
    others = []
    for j, d in enumerate(rng.choice(pool, n_d, replace=False)):
        off = (side * signs[j] * rng.uniform(0.14, 0.24)
               + depth * rng.uniform(-0.02, 0.18) * (1.0 + (signs[j] == 0) * 1.5))
        if target is None and j == 0:
            off = np.zeros(2)
        others.append((int(d), tx + float(off[0]), ty + float(off[1]),
                       float(rng.uniform(0, 2 * math.pi))))
    return {"context": _sim_context(rooms, rng), "xy": (tx, ty), "azimuth": az,
            "distance": float(rng.uniform(0.26, 0.42)), "height": float(rng.uniform(0.18, 0.34)),
            "look": (float(rng.uniform(-0.06, 0.06)), float(rng.uniform(-0.04, 0.04))),
            "others": others}


def _sim_scene(world, catalogue, target, yaw, pool, rooms, rng, session=None,
               min_pixels=200) -> Scene:
    """One frame: ``target`` (index into ``catalogue``, label index + 1; None: none) at
    ``yaw``. Without ``session``, a new arrangement (:func:`_sim_setup`) is drawn until the
    target shows at least ``min_pixels`` pixels; within a learning ``session`` the
    arrangement stays and only the head moves a little (±6° around the target, ±3 cm)."""
    for _ in range(8):
        setup = session if session is not None else _sim_setup(target, pool, rooms, rng)
        world.set_context(setup["context"])
        world.clear()
        tx, ty = setup["xy"]
        if target is not None:
            world.place(catalogue[target], tx, ty, yaw, label=target + 1)
        for d, x, y, a in setup["others"]:
            world.place(catalogue[d], x, y, a, label=d + 1)
        az, dist, height = setup["azimuth"], setup["distance"], setup["height"]
        if session is not None:
            az += float(rng.uniform(-0.1, 0.1))
            dist += float(rng.uniform(-0.03, 0.03))
            height += float(rng.uniform(-0.03, 0.03))
        lx, ly = setup["look"]
        world.look_at((tx + lx, ty + ly), distance=dist, azimuth=az, height=height)
        obs = world.observe()
        labels = obs.truth["labels"]
        if target is None or (labels == target + 1).sum() >= min_pixels:
            break
    placed = []
    order = ([target + 1] if target is not None else []) + [
        lab for lab in world.objects if target is None or lab != target + 1]
    for lab in order:
        m = labels == lab
        if not m.any():
            continue
        ys, xs = np.nonzero(m)
        placed.append(Placed(int(lab), m, (int(xs.min()), int(ys.min()),
                                           int(xs.max() - xs.min() + 1),
                                           int(ys.max() - ys.min() + 1))))
    return Scene(obs.image, placed, background="sim")


def sim_learn_angles(learn_views: int = len(LEARN_ANGLES)) -> list[float]:
    """The learning yaws (degrees) of the simulator's bench: ``learn_views`` evenly
    spaced over the turn (18: the COIL protocol's 0°, 20°, …, 340°)."""
    if learn_views < SIM_SESSIONS or learn_views % SIM_SESSIONS:
        raise ParameterError(f"learn_views must be a positive multiple of {SIM_SESSIONS} "
                             f"(one share per tutor session), got {learn_views}")
    return [round(360.0 * i / learn_views, 3) for i in range(learn_views)]


def sim_bench_scenes(photos, n_objects: int = 20, n_pool: int = 20, seed: int = 0,
                     n_negatives: int = 100, progress: bool = True,
                     learn_views: int = len(LEARN_ANGLES),
                     frame: tuple[int, int] = (320, 240)) -> tuple:
    """The simulator's version of :func:`bench_scenes`: the same protocol, in the room of
    :class:`curiosa.robot.SimulatedWorld`.

    ``n_objects + n_pool`` objects from :func:`curiosa.robot.object_catalogue`, each
    textured one wrapped in its own photograph; the learned ones are labels 1..n_objects
    (the pool's follow). The remaining photographs cover the walls, split in half: the
    learning rooms' and the test rooms' (``SIM_ROOMS`` each: 10 wall photographs, table
    and floor colour, in a third of them a photograph laid on the table as a cloth).
    An arrangement is a room of its split, a light (direction and strength), a place on the
    table, a viewpoint (26–42 cm away, 18–34 cm above the table, within ±40° of the
    front) and 1–2 pool objects beside the target; the target stands at the yaws of the
    COIL protocol (learning 0°, 20°, …; test 10°, 50°, …), or ``learn_views`` learning
    yaws evenly over the turn (:func:`sim_learn_angles`; the thesis learned each object
    from 100–600 frames). A learned object is shown in ``SIM_SESSIONS`` sessions of
    consecutive views (each a third of the turn), as a tutor turns it in front of the
    robot: one arrangement per session, the head moving a little between views. Every
    test frame has its own arrangement. Negatives show 1–3 pool objects.

    ``frame``: the camera's (width, height). Larger than 320 x 240, the learning loop's
    perception still runs at 320 x 240 (:func:`curiosa.extract_objects_scaled`) and the
    detectors learn from and search the full frames; the smallest target size scales
    with the frame's area.

    Returns the tuple of :func:`bench_scenes` (``views`` and ``bg_test`` are None);
    scene objects carry their visible masks (occlusion included).
    """
    rng = np.random.default_rng(seed)
    photos = [str(p) for p in photos]
    order = rng.permutation(len(photos))
    photos = [photos[i] for i in order]
    n_all = n_objects + n_pool
    if len(photos) < n_all + 2:  # a texture per object, a wall photograph per split
        raise DatasetError(f"sim bench: {len(photos)} photographs are too few for {n_all} "
                           "objects and the walls (at least objects + 2)")
    catalogue = object_catalogue(n_all, photos[:n_all], seed=seed)
    walls = photos[n_all:]
    rooms_learn = _sim_rooms(walls[: len(walls) // 2], SIM_ROOMS, rng)
    rooms_test = _sim_rooms(walls[len(walls) // 2 :], SIM_ROOMS, rng)
    learned = list(range(n_objects))
    pool = list(range(n_objects, n_all))
    angles = sim_learn_angles(learn_views)
    per_session = learn_views // SIM_SESSIONS
    jobs = [(o, a, rooms_learn, True) for o in learned for a in angles]
    jobs += [(o, a, rooms_test, False) for o in learned for a in TEST_ANGLES]
    jobs += [(None, 0, rooms_test, False)] * n_negatives
    it = jobs
    if progress:
        from tqdm import tqdm

        it = tqdm(jobs, desc="rendering the simulator's frames", unit="frame", leave=False)
    learn_scenes, tests = [], []
    fw, fh = frame
    min_pixels = round(200 * fw * fh / (320 * 240))
    with SimulatedWorld(width=fw, height=fh, seed=seed) as world:
        session, shown = None, 0
        for o, a, w, is_learn in it:
            if is_learn and shown % per_session == 0:
                session = _sim_setup(o, pool, w, rng)
            shown = shown + 1 if is_learn else 0
            s = _sim_scene(world, catalogue, o, math.radians(a), pool, w, rng,
                           session if is_learn else None, min_pixels=min_pixels)
            lab = None if o is None else o + 1
            (learn_scenes if is_learn else tests).append((s, lab))
    return (None, [o + 1 for o in learned], [o + 1 for o in pool], learn_scenes, tests,
            None)


def sim_photo_textured(n_objects: int = 20, n_pool: int = 20, seed: int = 0) -> list[int]:
    """Labels (1..n_objects) of the learned objects :func:`sim_bench_scenes` wraps in a
    photograph; the others are plain-coloured primitives or the duck, mug and soccer-ball
    meshes (the catalogue draws texture or not from its own seed, whatever the
    photographs)."""
    n_all = n_objects + n_pool
    cat = object_catalogue(n_all, [f"photo{i}" for i in range(n_all)], seed=seed)
    return [i + 1 for i, spec in enumerate(cat[:n_objects]) if spec.texture is not None]


def _photo_textured_pct(det_results: dict, labels: list[int]) -> dict:
    """Detection on the photo-textured learned objects, from a run's per-object hits."""
    hits = n = 0
    for lab in labels:
        h, t = det_results["per_object_hits"][str(lab)].split("/")
        hits, n = hits + int(h), n + int(t)
    return {"detection_pct": round(100.0 * hits / max(n, 1), 2), "objects": len(labels)}


def _grouping_text(protocol: dict) -> str:
    """The grouping's thresholds as the protocol line names them."""
    g = protocol["grouping"]
    return ", ".join(f"{k} = {g[k]:g}" for k in ("t_area", "t_aspect", "t_chroma",
                                                  "t_uniformity"))


def run_objects_bench(coil, backgrounds, n_objects: int = 20, n_scale: int = 50,
                      seed: int = 0, config: str | None = None, p: float = 0.4,
                      out="bench/results", min_members: int = 5, n_negatives: int = 100,
                      methods=("sift", "lite", "orb"), progress: bool = True,
                      world: str = "coil", cascades: bool = False,
                      cascade_params: dict | None = None, cascade_groups: str = "all",
                      workers: int | None = 0, scheduler: str | None = None,
                      learn_views: int = len(LEARN_ANGLES),
                      frame: tuple[int, int] = (320, 240),
                      t_chroma: float | None = None, t_area: float | None = None) -> dict:
    """Run the whole benchmark; write ``objects.md``, ``objects.json`` and
    ``objects_gallery.png`` to ``out`` (``objects-sim.*`` for ``world="sim"``); return
    the results (with a ``summary`` line).

    ``world="coil"`` composites COIL-100 views onto the ``backgrounds`` photographs
    (:func:`bench_scenes`); ``world="sim"`` renders the simulator's room
    (:func:`sim_bench_scenes`; the photographs texture the objects and the walls, and
    the 50-object frame-budget test, a COIL one, is not run). ``learn_views``: learning
    frames per object (18 by default; :func:`sim_learn_angles`, :func:`coil_learn_angles`).
    ``frame``: the simulator camera's (width, height); above 320 x 240 the perception
    runs on the frame shrunk to 320 x 240 and the detectors on the full frame (the
    composites are 320 x 240 only: COIL's views are 128 x 128).
    ``config``: the perception configuration; None: ``robot-mbd`` for the composites,
    ``tabletop`` for the simulator (as ``learn-objects`` chooses).
    ``t_chroma``, ``t_area``: the grouping's chromaticity and area thresholds; None: the
    ones that go with ``config``. The grouping's thresholds are
    :func:`curiosa.grouping.grouper_for`'s (for ``robot-mbd`` t_chroma 0.25 and t_area
    2, else the thesis's).

    ``cascades``: also train a Viola–Jones cascade for every detector group of the full
    pipeline (``cascade_groups="all"``, as the learning loop does) or for each learned
    object's largest group (``"largest"``) (:func:`_group_cascades`,
    :data:`BENCH_CASCADE_PARAMS`, ``cascade_params`` overriding them; about 1.5 minutes
    each on one core, trained on ``workers`` local dask processes, 0 for this process, or
    on the cluster at ``scheduler``) and measure them alone and together with the first
    keypoint method.
    """
    if world not in ("coil", "sim"):
        raise ParameterError(f"world must be 'coil' or 'sim', got {world!r}")
    learn_angles = (sim_learn_angles if world == "sim" else coil_learn_angles)(learn_views)
    frame = check_frame(frame)
    if world == "coil" and frame != (320, 240):
        raise ParameterError(f"frame {frame[0]}x{frame[1]}: the COIL composites are 320x240 "
                             "(COIL's views are 128 x 128); other frames need --world sim")
    cp = {**BENCH_CASCADE_PARAMS, **(cascade_params or {})} if cascades else None
    if cp is not None:  # named now, not after the pipeline's minutes of work
        check_cascade_params(cp)
        if cascade_groups not in CASCADE_GROUPS:
            raise ParameterError(f"cascade_groups must be one of {CASCADE_GROUPS}, got "
                                 f"{cascade_groups!r}")
        if workers is not None and workers < 0:
            raise ParameterError(f"workers must be >= 0, got {workers}")
    if config is None:
        config = "tabletop" if world == "sim" else "robot-mbd"
    resolve_config(config)  # an unknown name is refused now, not after the scenes
    grouping = {k: v for k, v in grouper_for(config, t_chroma, t_area).get_params().items()
                if k != "keep_pixels"}  # named now, checked
    t_start = time.perf_counter()
    cv2.setRNGSeed(seed)  # RANSAC; FLANN's randomised trees
    if world == "coil":
        views, learned, pool, learn_scenes, tests, bg_test = bench_scenes(
            coil, backgrounds, n_objects, seed, n_negatives, learn_views)
    else:
        photos = [str(b[0]) for root in backgrounds for b in list_backgrounds(root)]
        views, learned, pool, learn_scenes, tests, bg_test = sim_bench_scenes(
            photos, n_objects, n_objects, seed, n_negatives, progress, learn_views, frame)
    results: dict = {
        "protocol": {
            "seed": seed, "learned_objects": learned, "learn_views": learn_angles,
            "test_views": TEST_ANGLES, "learning_scenes": len(learn_scenes),
            "test_scenes": len(tests), "negative_scenes": n_negatives,
            "config": config, "p": p, "min_members": min_members,
            "backgrounds": [str(b) for b in backgrounds], "frame": list(frame),
            "world": world, "t_chroma": grouping["t_chroma"], "grouping": grouping,
        }
    }
    if cp is not None:
        results["protocol"]["cascade_params"] = cp
        results["protocol"]["cascade_groups"] = cascade_groups
    full, grouper, labels, dets, cascade_shown = _run_pipeline(
        "full", learn_scenes, tests, learned, views, config, p, min_members, methods,
        progress, cp, dict(groups=cascade_groups, workers=workers, scheduler=scheduler),
        grouping)
    results["full"] = full
    oracle, ogrouper, olabels, odets, _ = _run_pipeline("oracle", learn_scenes, tests, learned,
                                                     views, config, p, min_members, methods,
                                                     progress, grouping=grouping)
    results["oracle_extraction"] = oracle
    if world == "sim":  # the catalogue knows which objects carry a photograph
        photo = sim_photo_textured(n_objects, n_objects, seed)
        results["protocol"]["photo_textured_objects"] = photo
        for part in (full, oracle):
            for m in methods:
                part["detectors"][m]["photo_textured"] = _photo_textured_pct(
                    part["detectors"][m], photo)
    if world == "coil" and n_scale > 0:
        results["frame_budget"] = _scale_test(views, n_scale, pool, bg_test,
                                              np.random.default_rng(seed + 1), methods,
                                              progress)
    results["machine"] = {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "opencv": cv2.__version__,
                          "load_avg": [round(v, 2) for v in os.getloadavg()]}
    results["seconds"] = round(time.perf_counter() - t_start, 1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # the gallery shows the full pipeline when it learned something, else the oracle one
    use_full = full["grouping"]["objects_with_detector_group"] > 0
    g_src = (grouper, labels, dets) if use_full else (ogrouper, olabels, odets)
    results["gallery"] = "full pipeline" if use_full else "oracle extraction"
    stem = "objects" if world == "coil" else "objects-sim"
    if cascade_shown is not None and use_full:  # the keypoint gallery is that of the run
        # without cascades; this one shows what the cascades find
        _gallery(out / f"{stem}_gallery.png", grouper, labels, None, tests,
                 title=f"full pipeline: largest groups (top), cascade detections "
                 f"(the loop's rule, {CASCADE_NEIGHBOURS[0]} neighbours) on held-out views "
                 "(bottom)",
                 shown=cascade_shown)
    else:
        _gallery(out / f"{stem}_gallery.png", g_src[0], g_src[1], g_src[2][methods[0]],
                 tests, title=f"{results['gallery']}: largest groups (top), {methods[0]} "
                 "detections on held-out views (bottom)")
    (out / f"{stem}.json").write_text(json.dumps(results, indent=2))
    (out / f"{stem}.md").write_text(_markdown(results, methods))
    f, o = results["full"], results["oracle_extraction"]
    m0 = methods[0]
    results["summary"] = (
        f"extraction {f['extraction_iou50_pct']} % (thesis 82), right group "
        f"{f['grouping']['right_group_pct']} % / oracle {o['grouping']['right_group_pct']} % "
        f"(thesis 96), {m0} detection {f['detectors'][m0]['detection_pct']} % / oracle "
        f"{o['detectors'][m0]['detection_pct']} % (thesis 90.3), false positives "
        f"{f['detectors'][m0]['false_positive_pct']} % / "
        f"{o['detectors'][m0]['false_positive_pct']} % (thesis 0.5); see {out / (stem + '.md')}"
    )
    return results


def _frame_text(pr: dict) -> str:
    fw, fh = pr.get("frame", (320, 240))
    if (fw, fh) == (320, 240):
        return "320 x 240 frames"
    return (f"{fw} x {fh} frames (extraction and grouping on the frame shrunk to 320 x 240, "
            "fragments cut from the full frame, the detectors trained and run on it)")


def _markdown(r: dict, methods) -> str:
    pr = r["protocol"]
    sim = pr.get("world") == "sim"
    what = ("Frames rendered by the simulator (`curiosa.robot.SimulatedWorld`, pybullet's "
            "TinyRenderer): objects on a table in a room whose walls are covered with "
            "SOD/ECSSD photographs, 1–2 other objects beside the target, a random viewpoint, "
            "context and light per frame (`sim_bench_scenes`)" if sim else
            "COIL-100 views composited onto SOD/ECSSD photographs (away from their salient "
            "object) with 1–2 other COIL objects as distractors")
    lines = [
        "# Object learning benchmark (`curiosa bench objects"
        + (" --world sim" if sim else "") + "`)",
        "",
        f"{what}; {_frame_text(pr)}. Protocol and definitions: `curiosa/objects_bench.py` "
        "docstring.",
        "",
        f"- seed {pr['seed']}, {len(pr['learned_objects'])} learned objects "
        f"({pr['learning_scenes']} learning scenes: {len(pr['learn_views'])} per object, "
        f"{len(set(pr['learn_views']))} distinct views), {pr['test_scenes']} test "
        f"scenes (held-out views 10°+40°k, other "
        f"{'wall photographs' if sim else 'backgrounds'}; {pr['negative_scenes']} without "
        f"any learned object); perception config `{pr['config']}`, p = {pr['p']}; grouping "
        f"{_grouping_text(pr)}; a detector per group with >= "
        f"{pr['min_members']} fragments.",
        f"- machine: {r['machine']}; total {r['seconds']} s.",
        "",
        "| measure | thesis | full pipeline | oracle extraction |",
        "|---|---:|---:|---:|",
    ]
    f, o = r["full"], r["oracle_extraction"]
    lines.append(f"| correct extraction, IoU >= 0.5 (% of learning images) | 82 | "
                 f"{f['extraction_iou50_pct']} | (100) |")
    lines.append(f"| correct extraction, whole & nothing else (%) | 82 | "
                 f"{f['extraction_whole_nothing_else_pct']} | (100) |")
    lines.append(f"| fragments in the right group (%) | 96 | {f['grouping']['right_group_pct']} "
                 f"| {o['grouping']['right_group_pct']} |")
    lines.append(f"| groups / groups with >= N members | – | {f['grouping']['groups']} / "
                 f"{f['grouping']['groups_with_min_members']} | {o['grouping']['groups']} / "
                 f"{o['grouping']['groups_with_min_members']} |")
    lines.append(f"| learned objects with a detector | – | "
                 f"{f['grouping']['objects_with_detector_group']} | "
                 f"{o['grouping']['objects_with_detector_group']} |")
    lines.append(f"| ms per frame, extraction + grouping | – | "
                 f"{f['ms_per_frame_extract_and_group']} | "
                 f"{o['ms_per_frame_extract_and_group']} |")
    lines.append(f"| CPU ms per frame, extraction + grouping | – | "
                 f"{f['cpu_ms_per_frame_extract_and_group']} | "
                 f"{o['cpu_ms_per_frame_extract_and_group']} |")
    for m in methods:
        fd, od = f["detectors"][m], o["detectors"][m]
        thesis = "90.3 (SURF)"
        key = "detection_pct_objects_with_detector"
        fa, oa = fd[key], od[key]
        lines.append(f"| {m}: detection on held-out views (%) [objects with a detector] | "
                     f"{thesis} | {fd['detection_pct']} [{fa}] | {od['detection_pct']} [{oa}] |")
        lines.append(f"| {m}: detection, textured objects only (>= {TEXTURED_KEYPOINTS} "
                     f"keypoints per template; count) | 90.3 (SURF) | "
                     f"{fd['detection_pct_textured_objects']} ({fd['textured_objects']}) | "
                     f"{od['detection_pct_textured_objects']} ({od['textured_objects']}) |")
        if "photo_textured" in fd:
            fp_, op_ = fd["photo_textured"], od["photo_textured"]
            lines.append(f"| {m}: detection, objects wrapped in a photograph (count) | "
                         f"90.3 (SURF) | {fp_['detection_pct']} ({fp_['objects']}) | "
                         f"{op_['detection_pct']} ({op_['objects']}) |")
        lines.append(f"| {m}: false positives (% of image x object pairs) | 0.5 | "
                     f"{fd['false_positive_pct']} | {od['false_positive_pct']} |")
        if "without_exclusive" in fd:
            fw, ow = fd["without_exclusive"], od.get("without_exclusive", {})
            lines.append(f"| {m} keeping every detection (no `exclusive` rule): detection / "
                         f"false positives (%) | 90.3 / 0.5 | {fw['detection_pct']} / "
                         f"{fw['false_positive_pct']} | {ow.get('detection_pct', '–')} / "
                         f"{ow.get('false_positive_pct', '–')} |")
        for k, v in fd.get("by_min_inliers", {}).items():
            ov = od.get("by_min_inliers", {}).get(k, {})
            lines.append(f"| {m} with >= {k} inliers: detection / false positives (%) | "
                         f"90.3 / 0.5 | {v['detection_pct']} / {v['false_positive_pct']} | "
                         f"{ov.get('detection_pct', '–')} / "
                         f"{ov.get('false_positive_pct', '–')} |")
        lines.append(f"| {m}: ms per frame, detection (2 threads, no budget) | – | "
                     f"{fd['ms_per_frame_mean']} | {od['ms_per_frame_mean']} |")
    lines += _cascade_rows(f, o)
    fb = r.get("frame_budget")
    if fb is None:
        return "\n".join(lines + _markdown_tail(r, methods, sim))
    lines += [
        "",
        f"## {fb['objects']} learned objects, one core, 33 ms frame budget",
        "",
        f"{fb['test_images']} test frames (one held-out view per object, cluttered). "
        "Detectors trained from the 18 learning views' true cut-outs.",
        "",
        "Wall-clock times depend on what else the machine runs (see the load average "
        "above); the CPU time of a full search (every candidate verified, one thread, "
        "`cv2.setNumThreads(1)`, process pinned to one core; the least of "
        f"{CPU_REPEATS} runs, every frame going through all methods in turn so that they "
        "share the same load) is the work one core does per frame. In budget mode, index "
        "lookups and verifications not started by the deadline are skipped, but the frame's "
        "features, the first chunk of lookups and each object's first candidate always run.",
        "",
        "| method | templates | CPU ms/frame, full search (mean / p95) | full searches "
        "<= 33 ms CPU (%) | wall ms/frame in budget mode (mean / p95) | frames within "
        "budget, wall (%) | detection in 33 ms budget (%) | false pos. (%) | detection, "
        "full search (%) | false pos., full search (%) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m in fb.get("variants", methods):
        b = fb[m]
        lines.append(f"| {m} | {b['templates']} | {b['cpu_ms_per_frame_full_search_mean']} / "
                     f"{b['cpu_ms_per_frame_full_search_p95']} | "
                     f"{b['frames_full_search_within_33ms_cpu_pct']} | "
                     f"{b['ms_per_frame_mean']} / {b['ms_per_frame_p95']} | "
                     f"{b['frames_within_budget_pct']} | "
                     f"{b['detection_pct_33ms']} | {b['false_positive_pct_33ms']} | "
                     f"{b['detection_pct_no_budget']} | "
                     f"{b.get('false_positive_pct_no_budget', '–')} |")
    return "\n".join(lines + _markdown_tail(r, methods, sim))


def _variant_text(variant: str) -> str:
    """How a row's cascade rule differs from the loop's (see :func:`_variant_rule`)."""
    fixed = {
        "no-filter": ", without the colour filter",
        "by-neighbours": ", no colour filter, a shared place to the most windows",
        "every-place": (f", the loop's rule: colour distance ≤ {CASCADE_COLOUR_MAX}; "
                        "every cascade detection kept, also inside a keypoint "
                        "detection of another group"),
    }
    if variant in fixed:
        return fixed[variant]
    stages = [p[1:] for p in variant.split("-") if p.startswith("s")]
    cut = f", cut to the first {stages[0]} stages" if stages else ""
    _by, colour, share, box = _variant_rule(variant)
    way = f" one way (the object filling {share} of the window)" if share else ""
    sizes = [p[1:].split("x") for p in variant.split("-") if p.startswith("r")]
    size = (f", windows of {sizes[0][0]}-{sizes[0][1]} times its fragments' sizes"
            if sizes else "")
    over = ", colours over the object's box in the window" if box else ""
    return f"{cut}, the loop's rule: colour distance{way} ≤ {colour}{size}{over}"


def _cascade_rows(f: dict, o: dict) -> list[str]:
    if "cascades" not in f:
        return []
    rows = []
    for name, fd in f["cascades"].items():
        od = o.get("cascades", {}).get(name, {})
        k, _, variant = name.split("cascade-", 1)[1].partition("-")
        at = f"{k} neighbours" + _variant_text(variant)
        kp, _, inl = name.split("+")[0].partition("-i")
        kp = f"{kp} with >= {inl} inliers" if inl else kp
        what = (f"Viola–Jones cascade, {at}" if name.startswith("cascade")
                else f"{kp} or cascade ({at})")
        thesis = "81.3" if name.startswith("cascade") else "–"
        key = "detection_pct_objects_with_detector"
        rows.append(f"| {what}: detection on held-out views (%) [objects with a detector] | "
                    f"{thesis} | {fd['detection_pct']} [{fd[key]}] | "
                    f"{od.get('detection_pct', '–')} [{od.get(key, '–')}] |")
        rows.append(f"| {what}: false positives (% of image x object pairs) | 0.5 | "
                    f"{fd['false_positive_pct']} | {od.get('false_positive_pct', '–')} |")
        if (name.startswith("cascade") and k == str(CASCADE_NEIGHBOURS[0])
                and (re.fullmatch(r"s\d+", variant)
                     or any(p.startswith("r") for p in variant.split("-")))):
            rows.append(f"| cascades, {at}: ms per frame (all cascades, mean / p95) | – | "
                        f"{fd['ms_per_frame_mean']} / {fd['ms_per_frame_p95']} | "
                        f"{od.get('ms_per_frame_mean', '–')} / "
                        f"{od.get('ms_per_frame_p95', '–')} |")
        if name.startswith("cascade") and k == str(CASCADE_NEIGHBOURS[0]) and not variant:
            kind = fd.get("cascade_groups", "largest")
            kind = {"sets": "sets of linked"}.get(kind, kind)
            rows.append(f"| cascades ({kind} groups: "
                        f"{len(fd['training'])}): training s, sum over cascades / ms per "
                        f"frame (all cascades) | – | {fd.get('training_s_sum', '–')} / "
                        f"{fd['ms_per_frame_mean']} | "
                        f"{od.get('training_s_sum', '–')} / {od.get('ms_per_frame_mean', '–')} |")
            if "links" in fd:
                lk = fd["links"]
                per = lk["fragments_per_object"].values()
                rows.append(f"| linked sets of detector groups (sets holding groups of several "
                            f"objects) / fragments in the objects' sets, against their largest "
                            f"groups | – | {lk['linked_sets']} "
                            f"({lk['sets_of_several_objects']}) / "
                            f"{sum(v['linked_set'] for v in per)} against "
                            f"{sum(v['largest_group'] for v in per)} | – |")
    return rows


def _markdown_tail(r: dict, methods, sim: bool) -> list[str]:
    f = r["full"]
    stem = "objects-sim" if sim else "objects"
    pr = r["protocol"]
    extra = f" --seed {pr['seed']}" if pr["seed"] else ""
    if len(pr["learn_views"]) != len(LEARN_ANGLES):
        extra += f" --learn-views {len(pr['learn_views'])}"
    if not sim and "frame_budget" not in r:
        extra += " --scale-objects 0"
    if list(pr.get("frame", (320, 240))) != [320, 240]:
        extra += f" --frame {pr['frame'][0]}x{pr['frame'][1]}"
    config = pr.get("config", "robot-mbd")
    if config != ("tabletop" if sim else "robot-mbd"):  # the command's default
        extra += f" --config {config}"
    if pr["p"] not in (0.4, None):  # (None, the learned scale: not a flag)
        extra += f" --p {pr['p']:g}"
    chosen = grouper_for(config)  # the thresholds that go with it, unless asked otherwise
    for key, flag in (("t_chroma", "--t-chroma"), ("t_area", "--t-area")):
        if pr["grouping"][key] != getattr(chosen, key):
            extra += f" {flag} {pr['grouping'][key]:g}"
    if "cascades" in f:
        extra += " --group-cascades"
        if pr.get("cascade_groups", "largest") != "all":
            extra += f" --cascade-groups {pr.get('cascade_groups', 'largest')}"
    return ["", "Per-object hits (full pipeline, first method): "
            + ", ".join(f"{k}: {v}" for k, v in
                        f["detectors"][methods[0]]["per_object_hits"].items()),
            "", f"Gallery ({r.get('gallery', '')}): ", "",
            f"![gallery]({stem}_gallery.png)", "",
            "Re-run: `curiosa bench objects" + (" --world sim" if sim else "") + extra
            + "` (add `--quick` for a 5-object check).", ""]
