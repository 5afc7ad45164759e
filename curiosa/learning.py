"""The on-line object-learning loop of Fig. 9 (thesis §3.2, §3.5; spec §7–8).

For every frame:

1. **direct detection** — the keypoint detectors of the objects learned so far look for
   them in the whole frame, salient or not (Fig. 9's bottom arrow), and so do their
   Viola–Jones cascades when the learner trains them (``cascade=True``;
   :func:`best_cascade_windows`: one window per object, one object per place);
2. **extraction** — the salient objects are cut out (:func:`curiosa.extract_objects`);
3. **grouping** — the fragments join groups (Algorithm 1, :mod:`curiosa.grouping`);
4. **learning** — every group that has reached ``min_members`` fragments gets a keypoint
   detector trained from its fragments (and, with ``cascade=True``, a cascade whose
   negatives are :func:`cascade_negatives`: the group's recent frames with the object
   painted black, other recent frames with everything cut from them painted black, and
   fragments of the other-coloured groups), retrained
   whenever the group has grown by the factor ``retrain_growth`` since the last training.
   With ``cascade_link=True`` a cascade also learns from the groups linked to its own
   (:func:`curiosa.grouping.link_groups`' rule: the keypoint detectors find each other's
   fragments and the colours are close): one object's views split over several groups,
   and each set of linked groups has one cascade, under its largest group. With
   ``cascade_workers`` the cascades train off the loop, on dask workers, and each is
   stored in the first step after its training ends (:meth:`ObjectLearner.finish`
   stores the last ones).

Steps 2–4 of one frame and the detections of step 1 are one transaction of the
long-term memory (:meth:`curiosa.memory.Memory.step`).
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from ._validate import check_int
from .detectors.cascade import NoStageTrained, group_rectangles
from .detectors.keypoints import (
    Detection,
    KeypointDetector,
    ObjectModel,
    points_in_polygon,
    train_object,
)
from .errors import ParameterError
from .extraction import PERCEPTION_SIDE
from .grouping import chroma_distance, describe_crop, group_links
from .memory import Memory
from .parallel import BackgroundJobs

__all__ = ["CascadeDetection", "LOOP_CASCADE_PARAMS", "ObjectLearner", "StepResult",
           "CASCADE_COLOUR_SHARE", "CASCADE_MAX_COLOUR", "CASCADE_STAGES",
           "CASCADE_SIZE_RANGE", "RecentFrames", "best_cascade_windows", "cascade_colour_box",
           "cascade_negatives",
           "cascade_window_sides", "check_cascade_params", "fragment_aspect", "load_cascade",
           "one_blas_thread", "other_object_groups", "raw_cascade_windows"]


@dataclass
class StepResult:
    """What one frame did to the memory."""

    image_id: str
    n_fragments: int
    group_ids: list[int]
    detections: list[Detection] = field(default_factory=list)
    trained: list[int] = field(default_factory=list)
    ms_detect: float = 0.0
    ms_extract: float = 0.0
    ms_learn: float = 0.0
    cascade_detections: list[CascadeDetection] = field(default_factory=list)


def cascade_trainer():
    """The Viola–Jones trainer (:func:`curiosa.detectors.cascade.train_cascade`).

    Positives: the group's stored fragments; negatives: :func:`cascade_negatives` (the
    most recent source frames of the group with the fragment's box painted black, thesis
    §3.5.2.2; other recent frames with every cut-out painted black; fragments of the
    other-coloured groups). The learning loop trains one only when asked
    (``cascade=True``).
    """
    from .detectors.cascade import train_cascade

    return train_cascade


def train_cascade_job(crops: list[np.ndarray], masks: list, negatives: list[np.ndarray],
                      params: dict) -> tuple[str, dict, int] | None:
    """Train one cascade (:func:`cascade_trainer`) and return its OpenCV XML, its
    training figures and the number of fragments it learned from, or None when no stage
    could be trained (out of time, or of negatives). Module-level, so that dask workers
    can run it (``cascade_workers``)."""
    try:
        trainer = cascade_trainer()(crops, masks, negatives, **params)
    except NoStageTrained:
        return None
    return trainer.to_xml_string(), {
        "stages": len(trainer.stages_), "weak": sum(len(st) for st, _ in trainer.stages_),
        "training_s": round(trainer.training_time_, 1),
        "negative_images": trainer.n_negative_images_}, len(crops)


#: Kind under which a group's cascade is stored in the memory.
CASCADE_KIND = "cascade-opencv-xml"

#: Recent frames (all cut-outs painted black) kept as every cascade's extra negatives.
CASCADE_OTHER_FRAMES = 60

#: Fragments taken from each other-object group as a cascade's negatives.
CASCADE_GROUP_FRAGMENTS = 5

#: The most recent source frames of a group (its fragment's box painted black) among its
#: cascade's negatives.
CASCADE_OWN_FRAMES = 20

#: Frames the loop holds in RAM for its cascades' negatives (:class:`RecentFrames`): about
#: 70 MB of 320 x 240 frames, 280 MB of 640 x 480 ones.
CASCADE_FRAMES = 300


_BLAS_CONTROLLER = None


def one_blas_thread():
    """A context in which the BLAS libraries loaded so far use one thread.

    The loop multiplies small matrices (the "lite" and ORB detectors' index, 64-d
    descriptors), which a second OpenBLAS thread does not speed up: it spins between
    calls. On the composites' learning frames (``curiosa bench loop --frames 300``, two
    cores, two runs each way in turn) a "lite" learner took 36.1 / 36.5 ms of CPU per
    frame with one thread against 73.7 / 69.1 ms with two, for the same wall-clock stages;
    SIFT's CPU did not change. The libraries' own setting is back on leaving. Entering
    costs about 0.06 ms (``threadpoolctl``'s controller is made once, at the first use).
    """
    global _BLAS_CONTROLLER
    if _BLAS_CONTROLLER is None:
        from threadpoolctl import ThreadpoolController  # a dependency of scikit-learn

        _BLAS_CONTROLLER = ThreadpoolController()
    return _BLAS_CONTROLLER.limit(limits=1, user_api="blas")


class RecentFrames:
    """The frames a learning loop keeps for its cascades' negatives, each held once.

    A group's own negatives are its latest ``per_group`` source frames with its fragment's
    box painted black; the other negatives, the latest ``other`` frames with every
    fragment cut from them painted black (:func:`cascade_negatives`). The frames are
    painted when asked for, and only the latest ``max_frames`` are held, so the RAM stays
    bounded however many groups form: a painted copy per fragment, as the loop kept until
    session 25, took 1.4 MB per 320 x 240 composite frame (6 fragments) and never let go
    of a frame whose group stayed small. A group's frames older than the latest
    ``max_frames`` are no longer among its negatives.

    Parameters
    ----------
    max_frames : int, default CASCADE_FRAMES
        Frames held, at least ``other``.
    per_group : int, default CASCADE_OWN_FRAMES
    other : int, default CASCADE_OTHER_FRAMES
    """

    def __init__(self, max_frames: int = CASCADE_FRAMES, per_group: int = CASCADE_OWN_FRAMES,
                 other: int = CASCADE_OTHER_FRAMES) -> None:
        self.per_group = check_int(per_group, "per_group", 0)
        self.other = check_int(other, "other", 0)
        self.max_frames = check_int(max_frames, "max_frames", max(self.other, 1))
        # image id -> (frame, the boxes cut from it), oldest first
        self._frames: OrderedDict[str, tuple[np.ndarray, list[tuple[int, int, int, int]]]] = (
            OrderedDict())
        self._of_group: dict[int, deque] = {}  # group id -> (image id, box), oldest first
        self._latest: deque = deque(maxlen=self.other)  # image ids

    def __len__(self) -> int:
        return len(self._frames)

    def add(self, image_id: str, image: np.ndarray, boxes: Sequence[tuple[int, int, int, int]],
            group_ids: Sequence[int]) -> None:
        """Keep a copy of ``image`` whose fragments (``boxes``) joined ``group_ids``."""
        image_id = str(image_id)
        boxes = [tuple(int(v) for v in b) for b in boxes]
        self._frames[image_id] = (image.copy(), boxes)
        self._frames.move_to_end(image_id)
        while len(self._frames) > self.max_frames:
            self._frames.popitem(last=False)
        for box, gid in zip(boxes, group_ids, strict=True):
            self._of_group.setdefault(int(gid), deque(maxlen=self.per_group)).append(
                (image_id, box))
        self._latest.append(image_id)

    def forget(self, image_id: str) -> None:
        """Drop a frame and every group's entry for it (a learning step rolled back)."""
        image_id = str(image_id)
        if self._frames.pop(image_id, None) is None:
            return
        for gid, entries in list(self._of_group.items()):
            kept = [e for e in entries if e[0] != image_id]
            if len(kept) != len(entries):
                if kept:
                    self._of_group[gid] = deque(kept, maxlen=self.per_group)
                else:
                    del self._of_group[gid]
        self._latest = deque((i for i in self._latest if i != image_id), maxlen=self.other)

    @staticmethod
    def _painted(frame: np.ndarray, boxes) -> np.ndarray:
        out = frame.copy()
        for x, y, w, h in boxes:
            out[y : y + h, x : x + w] = 0
        return out

    def own(self, group_ids: Iterable[int]) -> list[np.ndarray]:
        """The groups' held source frames, each with its fragment's box painted black
        (group by group in the order given, oldest frame first)."""
        return [self._painted(self._frames[i][0], [box])
                for gid in group_ids for i, box in self._of_group.get(int(gid), ())
                if i in self._frames]

    def latest(self) -> list[np.ndarray]:
        """The latest ``other`` frames with every fragment painted black, oldest first."""
        return [self._painted(*self._frames[i]) for i in self._latest if i in self._frames]


def other_object_groups(group, groups, min_members: int = 2, max_distance: float = 0.35):
    """The groups (of ``groups``, ``min_members`` fragments or more) taken for other
    objects when training ``group``'s cascade: those whose chromaticity histogram is
    farther from ``group``'s than the grouping's own threshold (histogram-intersection
    distance ``max_distance``, :func:`curiosa.grouping.chroma_distance`). An object seen
    in several tutor sessions often forms several groups, which split on texture
    uniformity or shape rather than colour; so same-coloured groups are left out of the
    negatives."""
    cand = [h for h in groups if h.id != group.id and len(h) >= min_members]
    if not cand:
        return []
    dist = chroma_distance(group.chroma, np.stack([h.chroma for h in cand]))
    return [h for h, d in zip(cand, dist, strict=True) if d >= max_distance]


def cascade_negatives(own_frames: Iterable[np.ndarray], other_frames: Iterable[np.ndarray],
                      group, groups, fragments_of: Callable[[object], list[np.ndarray]],
                      max_distance: float = 0.35) -> list[np.ndarray]:
    """The negative images of ``group``'s cascade, as the loop and ``bench objects``
    assemble them.

    Parameters
    ----------
    own_frames : iterable of (H, W, 3) uint8 arrays
        The group's source frames with its fragment painted black (the thesis's choice).
    other_frames : iterable of (H, W, 3) uint8 arrays
        Other frames with every fragment cut from them painted black: an unlabelled frame
        may show the object, and only what was cut out can be removed.
    group, groups : Group, sequence of Group
        The group and all groups; :func:`other_object_groups` picks the other objects.
    fragments_of : callable
        ``fragments_of(other_group)`` gives up to :data:`CASCADE_GROUP_FRAGMENTS` of its
        fragment crops.
    max_distance : float, default 0.35
        The grouping's chromaticity threshold (``FragmentGrouper.t_chroma``).

    Returns
    -------
    list of uint8 arrays
    """
    negs = list(own_frames) + list(other_frames)
    for h in other_object_groups(group, groups, max_distance=max_distance):
        negs += list(fragments_of(h))[:CASCADE_GROUP_FRAGMENTS]
    return negs


#: Cascade training parameters of the on-line loop. Smaller than those of
#: ``curiosa bench objects --cascade`` (2000 positives, upsampled negatives, 20 stages,
#: minutes per object) so that a learning step holds the memory for at most about a
#: minute; ``ObjectLearner(cascade_params=...)`` overrides any of them.
LOOP_CASCADE_PARAMS: dict = {
    "n_positives": 500,
    "n_stages": 16,
    "neg_max_scale": 1.0,
    "neg_step": 2,
    "max_training_time": 90.0,
    "progress": False,
}


def check_cascade_params(overrides: dict | None) -> dict:
    """:data:`LOOP_CASCADE_PARAMS` with ``overrides``, checked before any training.

    Raises
    ------
    ParameterError
        Naming ``cascade_params`` and the unknown or invalid parameter, so that a bad
        value is refused at once, not after minutes of work.
    """
    from .detectors.cascade import CascadeTrainer

    params = {**LOOP_CASCADE_PARAMS, **(overrides or {})}
    try:
        CascadeTrainer(**params)._check_params()
    except TypeError as exc:  # an unknown parameter name
        raise ParameterError(f"cascade_params: {exc}") from None
    return params


@dataclass
class CascadeDetection:
    """A learned object found by its Viola–Jones cascade.

    Attributes
    ----------
    label : int
        The object's (group's) id.
    bbox : tuple of int
        ``(x, y, w, h)`` in the frame.
    """

    label: int
    bbox: tuple[int, int, int, int]
    neighbours: int = 0

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the bounding box."""
        x, y, w, h = self.bbox
        return (x + w / 2.0, y + h / 2.0)


#: Scale step of the cascades' sliding window (OpenCV's default, as in ``cascade.md``).
CASCADE_SCALE_STEP = 1.1


#: The window sides a cascade searches, as multiples of the smallest and largest window
#: its training fragments filled (:func:`cascade_window_sides`;
#: ``ObjectLearner(cascade_size_range=...)``). The camera sees an object at about the
#: distances it learned it from, and ``detectMultiScale`` spends most of its time on the
#: small windows of the full-size frame, which then need not be searched. On the
#: simulator bench (20 linked cascades, 12 stages, 640 x 480 frames, the loop's one-way
#: colours; docs/objects.md, session 19), (0.5, 2) cost 5.0 / 5.2x less per frame than
#: every size (seeds 1 / 0) and found 62.8 / 46.7 % of the held-out views at 0.43 / 0.16 %
#: false positives, against 63.9 / 45.6 % at 0.50 / 0.20 %; (0.67, 1.5): 9.6x less,
#: 61.1 / 45.0 % at 0.48 / 0.13 %.
CASCADE_SIZE_RANGE = (0.5, 2.0)


def cascade_window_sides(bboxes: Iterable[tuple[int, int, int, int]],
                         size_range: tuple[float, float] = CASCADE_SIZE_RANGE,
                         margin: float = 0.08) -> tuple[int, int]:
    """The smallest and largest window side a cascade searches for its object.

    Parameters
    ----------
    bboxes : iterable of (x, y, w, h)
        The bounding boxes of the fragments the cascade learned from, in frame pixels.
    size_range : (float, float), default :data:`CASCADE_SIZE_RANGE`
        ``(low, high)`` with ``0 < low <= 1 <= high``: multiples of the smallest and the
        largest window those fragments filled; ``high`` may be ``inf`` (no upper limit).
    margin : float, default 0.08
        The free margin of the cascade's window on each side (the trainer's ``margin``):
        a fragment whose larger side is ``s`` fills a window of side ``s / (1 - 2
        margin)``.

    Returns
    -------
    (int, int)
        ``(smallest, largest)`` window side in pixels, for ``detectMultiScale``'s
        ``minSize`` and ``maxSize``; ``largest`` is 0 when unlimited.
    """
    lo, hi = check_size_range(size_range)
    sides = [max(int(b[2]), int(b[3])) for b in bboxes]
    if not sides:
        raise ParameterError("cascade_window_sides needs at least one fragment bounding box")
    fill = 1.0 - 2.0 * float(margin)
    if not 0.0 < fill <= 1.0:
        raise ParameterError(f"margin must be in [0, 0.5), got {margin!r}")
    smallest = int(lo * min(sides) / fill)
    largest = 0 if np.isinf(hi) else int(np.ceil(hi * max(sides) / fill))
    return smallest, largest


def check_size_range(value, name: str = "size_range") -> tuple[float, float]:
    """``value`` as a (low, high) pair with 0 < low <= 1 <= high, else a ParameterError."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a pair (low, high), got {value!r}") from None
    if not (0.0 < lo <= 1.0 <= hi):
        raise ParameterError(f"{name} must have 0 < low <= 1 <= high, got {value!r}")
    return lo, hi


def raw_cascade_windows(cascades: dict[int, cv2.CascadeClassifier], image: np.ndarray,
                        sides: dict[int, tuple[int, int]] | None = None
                        ) -> dict[int, np.ndarray]:
    """Every window each cascade accepts in a frame, before grouping.

    Parameters
    ----------
    cascades : dict of int to cv2.CascadeClassifier
        The cascades, by group id.
    image : (H, W, 3) RGB or (H, W) grey uint8 array
    sides : dict of int to (int, int), optional
        The smallest and largest window side to search per group id
        (:func:`cascade_window_sides`; largest 0: unlimited). Groups not in it, or
        None: every size.

    Returns
    -------
    dict of int to (n, 4) int ndarray
        ``(x, y, w, h)`` windows per group id.
    """
    g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    out = {}
    for gid, cc in cascades.items():
        lo, hi = (sides or {}).get(gid, (0, 0))
        out[gid] = np.asarray(cc.detectMultiScale(g, CASCADE_SCALE_STEP, 0, minSize=(lo, lo),
                                                  maxSize=(hi, hi))).reshape(-1, 4)
    return out


#: The loop's largest chromaticity distance between a cascade's window and its group
#: (``ObjectLearner(cascade_max_colour=...)``), and the stages each learned cascade runs
#: with (``ObjectLearner(cascade_stages=...)``; the memory keeps every stage trained).
#: Until session 17: every stage and 0.6 (picked on a five-object simulator run), which at
#: the loop's 3 neighbours fired on 1.6-1.8 % of the (frame, object) pairs of the
#: 20-object simulator bench. Cut to 12 stages and within 0.3 (symmetric distance, the
#: first change of session 18), three trainings (seeds 0 and 1, largest groups; seed 0,
#: linked groups) gave 38.3 / 42.2 / 39.4 % of the
#: held-out views at 0.18 / 0.39 / 0.11 %, and SIFT or cascade 82.2 / 67.2 / 80.6 % at
#: 0.46 / 0.96 / 0.41 % (every stage, 0.6: 83.3 / 69.4 / 83.3 % at 1.7 / 1.9 / 1.7 %);
#: the thesis's cascade: 81.3 % at about 0.5 % (docs/objects.md, sessions 17-18).
CASCADE_MAX_COLOUR = 0.2
CASCADE_STAGES = 12
#: ``ObjectLearner(cascade_colour_share=...)``: the loop compares a window's colours with
#: its group's one way (:func:`best_cascade_windows`' ``colour_share``), within
#: :data:`CASCADE_MAX_COLOUR`. Chosen on seed 1 of the simulator bench, linked cascades,
#: 12 stages, 3 neighbours: 64.4 % at 0.50 % (symmetric within 0.3: 49.4 % at 0.27 %);
#: checked on seed 0: 45.6 % at 0.20 % and SIFT or cascade 84.4 % at 0.50 % (symmetric:
#: 39.4 % at 0.11 %, 80.6 % at 0.41 %; docs/objects.md, session 18).
CASCADE_COLOUR_SHARE = 0.7


def _check_share(value, name: str) -> float | None:
    """``value`` if it is None or a number in (0, 1], else a ParameterError naming it."""
    if value is not None and (isinstance(value, bool)
                              or not isinstance(value, int | float | np.floating)
                              or not 0.0 < value <= 1.0):
        raise ParameterError(f"{name} must be in (0, 1] or None, got {value!r}")
    return value

#: Share of a cascade window cut from each side before its colours are compared with the
#: group's: the free margin the cascade was trained with (``margin`` 0.08 of the object on
#: each side) and a little more, so that the window's centre stands for the object.
CASCADE_COLOUR_INSET = 0.1


def fragment_aspect(bboxes: Iterable[tuple[int, int, int, int]]) -> float:
    """The median width over height of fragments' ``(x, y, w, h)`` bounding boxes: the
    shape :func:`cascade_colour_box` expects of their object."""
    ratios = [max(int(b[2]), 1) / max(int(b[3]), 1) for b in bboxes]
    if not ratios:
        raise ParameterError("fragment_aspect needs at least one fragment bounding box")
    return float(np.median(ratios))


def cascade_colour_box(bbox: tuple[int, int, int, int], aspect: float | None = None,
                       margin: float = 0.08) -> tuple[int, int, int, int]:
    """The part of a cascade's window whose colours stand for the object.

    Parameters
    ----------
    bbox : (x, y, w, h)
        The cascade's window.
    aspect : float, optional
        The object's width over height (its group's fragments' median): the box the
        object fills in the window, as the cascade trainer placed it (centred, its
        larger side filling ``1 - 2 * margin`` of the window). None: the window without
        :data:`CASCADE_COLOUR_INSET` of each side.
    margin : float, default 0.08
        The cascade trainer's free margin on each side of the object's larger side.

    Returns
    -------
    (x, y, w, h)
        Integer box, at least 1 x 1, inside the window.
    """
    x, y, w, h = (int(v) for v in bbox)
    if aspect is None:
        dx, dy = int(w * CASCADE_COLOUR_INSET), int(h * CASCADE_COLOUR_INSET)
        return x + dx, y + dy, max(w - 2 * dx, 1), max(h - 2 * dy, 1)
    fill = 1.0 - 2.0 * margin
    if aspect * h >= w:  # the object's width fills the window's
        ow, oh = w * fill, w * fill / aspect
    else:
        ow, oh = h * fill * aspect, h * fill
    ow, oh = max(int(round(ow)), 1), max(int(round(oh)), 1)
    return x + (w - ow) // 2, y + (h - oh) // 2, ow, oh


def best_cascade_windows(raw: dict[int, np.ndarray], min_neighbours: int = 3,
                         sizes: dict[int, tuple[float, float]] | None = None,
                         image: np.ndarray | None = None,
                         chroma: dict[int, np.ndarray] | None = None,
                         max_colour_distance: float | None = None,
                         colour_share: float | None = None,
                         aspects: dict[int, float] | None = None
                         ) -> list[CascadeDetection]:
    """The detections of a frame's cascades: the rule of the learning loop and of
    ``bench objects --group-cascades``.

    Each cascade's raw windows are grouped as ``detectMultiScale`` groups them
    (``cv2.groupRectangles``'s rule and output, eps 0.2,
    :func:`curiosa.detectors.cascade.group_rectangles`; a group needs more than
    ``min_neighbours`` windows) and the group with most windows is its detection, since
    an object is in a frame at most once. Then one place shows one object: strongest
    first, a detection whose centre lies in a kept detection of another cascade is
    dropped, or, given
    ``image`` and ``chroma``, it takes that place when its colours are closer to its own
    group's than the kept detections' to theirs (chromaticity histogram-intersection
    distance, :func:`curiosa.grouping.chroma_distance`, over the window without its
    margin). Weak cascades of same-shaped objects fire on each other's objects, and the
    one with more windows is not always the right one; the colour says which is. With
    ``max_colour_distance`` a detection whose colours are farther than that from its
    group's is dropped first (a cascade learns shape and shading, not colour).

    Parameters
    ----------
    raw : dict of int to (n, 4) array
        :func:`raw_cascade_windows`.
    min_neighbours : int, default 3
        OpenCV's ``minNeighbors``: higher is stricter.
    sizes : dict of int to (float, float), optional
        Keep only windows whose side is within ``(smallest, largest)`` for that group.
        The same windows, found faster: :func:`raw_cascade_windows`' ``sides``, which
        does not search the other sizes at all (the learning loop's way).
    image : (H, W, 3) uint8 RGB array, optional
        The frame, to settle two cascades claiming one place by colour.
    chroma : dict of int to (bins, bins) array, optional
        Each group's chromaticity histogram (``Group.chroma``), with ``image``.
    max_colour_distance : float, optional
        In (0, 1]; needs ``image`` and ``chroma``.
    colour_share : float in (0, 1], optional
        Compare colours one way: the distance becomes ``1 - sum(min(H_G, H_W / s))``,
        the share of the group's colours the window lacks when the object may fill only
        ``s`` of the window (the rest is background, whose colours then cost nothing).
        None: the symmetric intersection distance, under which a window the object
        fills by 60 % is at least 0.4 from its group even when the colours agree.
    aspects : dict of int to float, optional
        Each group's width over height: compare the colours over the box its object
        fills in the window (:func:`cascade_colour_box`), not the whole window; a group
        not in it (or None): the window without its margin.

    Returns
    -------
    list of CascadeDetection
        With ``neighbours`` set to the window count of the group.
    """
    scored = []
    for gid, r in raw.items():
        r = np.asarray(r).reshape(-1, 4)
        if sizes is not None:
            lo, hi = sizes[gid]
            r = r[(r[:, 2] >= lo) & (r[:, 2] <= hi)]
        if not len(r):
            continue
        boxes, w = group_rectangles(r, min_neighbours, 0.2)  # cv2.groupRectangles'
        if len(boxes):
            best = int(np.argmax(w))
            scored.append(CascadeDetection(gid, tuple(int(v) for v in boxes[best]),
                                           int(w[best])))
    by_colour = image is not None and chroma is not None and image.ndim == 3
    dist: dict[int, float] = {}

    def colour_distance(d: CascadeDetection) -> float:
        if d.label not in chroma:
            return 1.0
        if d.label not in dist:
            x, y, w, h = cascade_colour_box(d.bbox, (aspects or {}).get(d.label))
            crop = image[max(y, 0) : y + h, max(x, 0) : x + w]
            if not crop.size:
                dist[d.label] = 1.0
            else:
                hw = describe_crop(np.ascontiguousarray(crop)).chroma
                if colour_share is not None:
                    hw = hw / np.float32(colour_share)
                dist[d.label] = float(chroma_distance(chroma[d.label], hw)[0])
        return dist[d.label]

    _check_share(colour_share, "colour_share")
    if max_colour_distance is not None:
        if not by_colour:
            raise ParameterError("max_colour_distance needs the frame (image) and the "
                                 "groups' histograms (chroma)")
        scored = [d for d in scored if colour_distance(d) <= max_colour_distance]
    keep: list[CascadeDetection] = []
    for d in sorted(scored, key=lambda d: -d.neighbours):
        cx, cy = d.center
        clash = [k for k in keep if k.bbox[0] <= cx <= k.bbox[0] + k.bbox[2]
                 and k.bbox[1] <= cy <= k.bbox[1] + k.bbox[3]]
        if not clash:
            keep.append(d)
        elif by_colour and all(colour_distance(d) < colour_distance(k) for k in clash):
            keep = [k for k in keep if k not in clash] + [d]
    return keep


def keypoints_hold_places(cascade_dets: list[CascadeDetection],
                          keypoint_dets: list) -> list[CascadeDetection]:
    """``cascade_dets`` without those whose window centre lies inside the outline of a
    keypoint detection of another group.

    One place shows one object (as among the cascades, :func:`best_cascade_windows`,
    and among the keypoint detectors, ``KeypointDetector(exclusive=...)``), and a
    keypoint detection, checked by a homography over many matched descriptors, holds its
    place against a cascade, which sees grey-level shape only. A cascade of the same
    group at that place says nothing new and is kept.

    Parameters
    ----------
    cascade_dets : list of CascadeDetection
    keypoint_dets : list of curiosa.detectors.keypoints.Detection
        With ``outline`` (4, 2) in frame coordinates.
    """
    if not keypoint_dets:
        return list(cascade_dets)
    kept = []
    for c in cascade_dets:
        centre = np.asarray([c.center], dtype=float)
        if any(k.label != c.label
               and bool(points_in_polygon(centre, np.asarray(k.outline, float))[0])
               for k in keypoint_dets):
            continue
        kept.append(c)
    return kept


def load_cascade(xml: str | bytes) -> cv2.CascadeClassifier:
    """A ``cv2.CascadeClassifier`` read from OpenCV cascade XML held in memory.

    Raises
    ------
    ParameterError
        When the text is not a cascade OpenCV can read.
    """
    text = xml.decode("utf-8", "replace") if isinstance(xml, bytes) else str(xml)
    cc = cv2.CascadeClassifier()
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        ok = cc.read(fs.getFirstTopLevelNode())
    except (cv2.error, SystemError):  # OpenCV's parser raises either on malformed text
        ok = False
    if not ok or cc.empty():
        raise ParameterError("not an OpenCV cascade XML that cv2.CascadeClassifier can read")
    return cc


class ObjectLearner:
    """Learns objects from a stream of frames into a :class:`~curiosa.memory.Memory`.

    Parameters
    ----------
    memory : Memory
        Where fragments, groups and detectors are kept; detectors already stored in it
        are loaded, so a reopened memory recognises what it learned before. Its grouper
        groups the fragments: ``Memory(path, new_grouper=grouper_for(config))``
        (:func:`curiosa.grouping.grouper_for`) gives a new memory the grouping measured
        with ``config`` and lets a reopened one keep its own, as ``learn-objects`` does.
    min_members : int, default 5
        A group gets a detector once it has this many fragments.
    method : {"sift", "lite", "orb"}, default "sift"
        Keypoint type.
    retrain_growth : float, default 1.5
        Retrain a group's detector when it has grown by this factor since.
    max_templates : int, default 18
        Templates per object (fragments chosen evenly along the group).
    p : float or None, default 0.4
        Attention scale passed to :func:`curiosa.extract_objects`.
    config : str, default "robot-mbd"
        Perception configuration.
    budget_ms : float or None, default 33
        Per-frame time budget of the direct detection.
    cascade : bool, default False
        Also train a Viola–Jones cascade for every group that gets a keypoint detector
        (:mod:`curiosa.detectors.cascade`, exported as OpenCV cascade XML and kept in the
        memory), and run the stored cascades in the direct detection of every frame
        (``StepResult.cascade_detections``). Training takes up to about a minute per
        group (see ``cascade_params``).
    cascade_params : dict, optional
        Overrides of :data:`LOOP_CASCADE_PARAMS` (any :class:`CascadeTrainer` parameter).
    cascade_neighbours : int, default 3
        A cascade's window counts when more than this many raw windows group around it
        (OpenCV's ``minNeighbors``; :func:`best_cascade_windows`). Higher is stricter:
        on the simulator (seed 0, linked cascades, the default stages and colours) 3 /
        12 / 24 give 45.6 / 45.6 / 43.9 % detection at 0.20 / 0.14 / 0.13 % false
        positives (docs/objects.md).
    cascade_max_colour : float or None, default 0.2
        Drop a cascade's window whose chromaticity histogram is farther than this from its
        group's (histogram-intersection distance in (0, 1], :data:`CASCADE_MAX_COLOUR`): a
        cascade sees grey levels only, so it fires on other objects of the object's
        shape; None (or 1) keeps every window, as the thesis does.
    cascade_colour_share : float or None, default 0.7
        Compare a window's colours with its group's one way
        (:func:`best_cascade_windows`'s ``colour_share``, :data:`CASCADE_COLOUR_SHARE`):
        the object may fill only this share of the window. None: the symmetric distance
        (with ``cascade_max_colour=0.3``, the session-17 rule).
    cascade_stages : int or None, default 12
        Run each cascade cut to its first this many stages
        (:func:`curiosa.detectors.cascade.truncate_cascade`, :data:`CASCADE_STAGES`); the
        memory keeps every stage trained, so this can change when the memory is
        reopened. Fewer stages find more held-out views of the object and more clutter,
        which the colour filter (``cascade_max_colour``) then rejects. None: every stage
        trained (as the thesis). The defaults' measurements: :data:`CASCADE_MAX_COLOUR`.
    cascade_link : bool, default True
        Train each cascade on the fragments of every group linked to its group as well,
        directly or through others (a group links to another when that group's keypoint
        detector, searched as if the group had never been learned, fires on one of its
        fragments and their colours are within :data:`curiosa.grouping.LINK_MAX_CHROMA`;
        :func:`curiosa.grouping.group_links`); the linked groups' fragments are then no
        negatives either. A group's links are looked for when its keypoint detector is
        (re)trained, against the detectors trained before it, and kept in the memory
        with that detector (the cascade's ``linked_groups`` and ``positives`` in its
        stored meta). Each set of linked groups then has one cascade, stored under its
        largest group (:meth:`cascade_owner`) and retrained when any of its groups is
        due; the cascades its other groups had are dropped (until session 21 every
        group had its own, trained on its set's fragments: on the simulator's seed 0, 89
        cascades where one per set needs 53, each costing detection time). On the
        simulator bench a cascade for every set (``--cascade-groups sets``) found 76.7 /
        83.3 % of seeds 0 / 1's held-out views at 0.50 / 0.52 % false positives
        (sessions 20–21, the other defaults). One cascade per object's linked groups
        (``curiosa bench objects --cascade-groups linked``, docs/objects.md, session 18)
        found 49.4 % of seed 1's held-out views at 0.27 % false positives where one per
        object's largest group found 42.2 % at 0.39 % (12 stages, colour within 0.3, 3
        neighbours); on seed 0, whose groups link less, 39.4 % at 0.11 % against 38.3 %
        at 0.18 %. False: each cascade learns from its own group only.
    cascade_object_box : bool, default True
        Compare a window's colours with its group's over the box the object fills in
        the window (:func:`cascade_colour_box` with the median shape of the fragments
        the cascade learned from), not over the window without its margin: a long object
        fills a small share of its square window. On the simulator bench (seeds 1 / 0,
        linked cascades, the other defaults; docs/objects.md, session 19) the cascades
        found 67.8 / 52.2 % of the held-out views at 0.48 / 0.16 % false positives,
        against 62.8 / 46.7 % at 0.43 / 0.16 % over the window. False: the window
        without :data:`CASCADE_COLOUR_INSET` of each side.
    cascade_size_range : (float, float) or None, default (0.5, 2)
        Search each cascade's windows only between these multiples of the smallest and
        largest window its training fragments filled (:func:`cascade_window_sides`,
        :data:`CASCADE_SIZE_RANGE`), the fragments of its linked groups included. None:
        every size, as the thesis (and this loop until session 19).
    keypoints_first : bool, default True
        Drop a cascade's window centred inside the outline of another group's keypoint
        detection in the same frame (:func:`keypoints_hold_places`).
    cascade_frames : int, default 300
        Frames held in RAM for the cascades' negatives (:class:`RecentFrames`,
        :data:`CASCADE_FRAMES`; at least :data:`CASCADE_OTHER_FRAMES`): a group's own
        frames older than these are no longer among them. They are not stored in the
        memory, so a reopened memory's cascades start without them.
    cascade_workers : int, default 0
        With ``cascade``: 0 trains each due cascade inside the step that made it due, so
        the frame waits for it (up to a minute) and a run is repeatable. N >= 1 trains
        them off the loop, "offline" as the thesis did (§3.5.2.2), on a local dask
        cluster of N worker processes (:class:`curiosa.parallel.BackgroundJobs`): the
        step only queues the set, a free worker takes the queued set with the most
        fragments, and a finished cascade is stored in the first step after it (or by
        :meth:`finish`). Which frame a cascade starts to run at then depends on the
        machine. Sets whose cascade was queued or training when the process stopped
        are queued again when the memory is reopened.
    cascade_scheduler : str or None
        With ``cascade_workers``: the address of a dask scheduler to train on instead of
        a local cluster (``tcp://host:8786``).
    threads : int, default 2
        Threads of the keypoint matching.
    perception_side : int or None, default 320
        Extraction and grouping run on the frame shrunk to this long side (the thesis's
        320 x 240), the fragments are cut from the full frame and the detectors learn
        from it and search it (:func:`curiosa.extract_objects_scaled`). On the
        simulator, SIFT found 72.8 / 45.6 % of the held-out views from 640 x 480 frames,
        against 57.8 / 30.6 % from 320 x 240 ones (seeds 0 / 1, docs/objects.md). None:
        everything at the frame's own size.

    Attributes
    ----------
    detector : KeypointDetector
        The keypoint detectors of the learned objects.
    cascades : dict of int to cv2.CascadeClassifier
        The cascades of the learned objects, by the group they are stored under (each
        set's :meth:`cascade_owner`; empty unless ``cascade``).
    trained_at : dict of int to int
        Members of each group when its detector was last trained.
    cascade_sides_ : dict of int to (int, int)
        The smallest and largest window side each cascade searches
        (``cascade_size_range``), by group id.
    cascade_aspects_ : dict of int to float
        The median width over height of the fragments each cascade learned from
        (``cascade_object_box``), by group id.
    frames_ : RecentFrames
        The recent frames the cascades' negatives are painted from (with ``cascade``).
    links_ : dict of int to set of int
        The groups linked to each group, both ways (found with ``cascade=True`` and
        ``cascade_link=True``, read back from the memory either way).
    cascades_waiting_ : list of frozenset of int
        With ``cascade_workers``: the sets of groups whose cascade is queued, not yet
        training.
    cascades_training_ : list of frozenset of int
        With ``cascade_workers``: the sets whose cascade is training (or trained and not
        yet stored).

    Notes
    -----
    With ``cascade_workers``, call :meth:`finish` (or use the learner as a context
    manager) at the end: it stores the cascades still training and shuts the workers
    down.
    """

    def __init__(self, memory: Memory, min_members: int = 5, method: str = "sift",
                 retrain_growth: float = 1.5, max_templates: int = 18, p: float | None = 0.4,
                 config: str = "robot-mbd", budget_ms: float | None = 33.0,
                 cascade: bool = False, cascade_params: dict | None = None,
                 cascade_neighbours: int = 3,
                 cascade_max_colour: float | None = CASCADE_MAX_COLOUR,
                 cascade_colour_share: float | None = CASCADE_COLOUR_SHARE,
                 cascade_stages: int | None = CASCADE_STAGES,
                 cascade_link: bool = True,
                 cascade_size_range: tuple[float, float] | None = CASCADE_SIZE_RANGE,
                 cascade_object_box: bool = True,
                 keypoints_first: bool = True, cascade_frames: int = CASCADE_FRAMES,
                 cascade_workers: int = 0, cascade_scheduler: str | None = None,
                 threads: int = 2, perception_side: int | None = PERCEPTION_SIDE) -> None:
        if min_members < 1:
            raise ParameterError(f"min_members must be >= 1, got {min_members!r}")
        if retrain_growth <= 1.0:
            raise ParameterError(f"retrain_growth must be > 1, got {retrain_growth!r}")
        self.perception_side = check_int(perception_side, "perception_side", 16, optional=True)
        self.memory = memory
        self.min_members = int(min_members)
        self.method = method
        self.kind = f"keypoints-{method}"
        self.retrain_growth = float(retrain_growth)
        self.max_templates = int(max_templates)
        self.p = p
        self.config = config
        self.cascade = bool(cascade)
        self.cascade_neighbours = check_int(cascade_neighbours, "cascade_neighbours", 0)
        self.cascade_max_colour = _check_share(cascade_max_colour, "cascade_max_colour")
        self.cascade_colour_share = _check_share(cascade_colour_share, "cascade_colour_share")
        self.cascade_stages = check_int(cascade_stages, "cascade_stages", 1, optional=True)
        self.cascade_link = bool(cascade_link)
        self.cascade_size_range = (None if cascade_size_range is None
                                   else check_size_range(cascade_size_range,
                                                         "cascade_size_range"))
        self.cascade_object_box = bool(cascade_object_box)
        self.keypoints_first = bool(keypoints_first)
        self.cascade_params = (check_cascade_params(cascade_params) if self.cascade
                               else {**LOOP_CASCADE_PARAMS, **(cascade_params or {})})
        self.cascade_workers = check_int(cascade_workers, "cascade_workers", 0)
        self.cascade_scheduler = cascade_scheduler
        # off the loop (cascade_workers or a scheduler): the sets queued and in training
        self._jobs = (BackgroundJobs(max(1, self.cascade_workers), cascade_scheduler)
                      if self.cascade and (self.cascade_workers or cascade_scheduler)
                      else None)
        self._waiting: set[frozenset[int]] = set()
        if self._jobs is not None and cascade_scheduler is not None:
            self._jobs.start()  # a wrong address is refused here, not after a frame
        self.detector = KeypointDetector(method, budget_ms=budget_ms, threads=threads)
        # cascade only: the recent frames its negatives are painted from
        self.frames_ = RecentFrames(
            check_int(cascade_frames, "cascade_frames", CASCADE_OTHER_FRAMES))
        # trained in this step (XML, the groups it learned from), loaded after it
        self._new_cascades: dict[int, tuple[str, set[int]]] = {}
        self._dropped_cascades: set[int] = set()  # in this step: joined another's set
        self.trained_at: dict[int, int] = {}
        self._look_at_all = True  # at the next step, every group may be due (see _due)
        self.links_: dict[int, set[int]] = {}
        for row in memory.detectors(self.kind):
            model = ObjectModel.from_bytes(row["data"])
            if model.templates:  # as step() adds them (a group may give no keypoints)
                self.detector.add(model)
            self.trained_at[row["group_id"]] = row["n_members"]
            self._add_links(row["group_id"], (row["meta"] or {}).get("links", ()))
        self.cascades: dict[int, cv2.CascadeClassifier] = {}
        self.cascade_sides_: dict[int, tuple[int, int]] = {}
        self.cascade_aspects_: dict[int, float] = {}
        if self.cascade:
            for row in memory.detectors(CASCADE_KIND):
                gid = row["group_id"]
                try:
                    self.cascades[gid] = self._load_cascade(row["data"])
                except ParameterError:
                    raise ParameterError(
                        f"{memory.path}: the stored cascade of group {gid} "
                        "cannot be read by OpenCV"
                    ) from None
                self._set_shape(gid, {gid, *(row["meta"] or {}).get("linked_groups", ())})
            if self._jobs is not None:  # a stopped run's queue, made again
                self._waiting = self._sets_without_cascade()

    def _load_cascade(self, xml: str | bytes) -> cv2.CascadeClassifier:
        """A stored cascade as this learner runs it (``cascade_stages``)."""
        if self.cascade_stages is not None:
            from .detectors.cascade import truncate_cascade

            xml = truncate_cascade(xml, self.cascade_stages)
        return load_cascade(xml)

    def _set_shape(self, group_id: int, groups: Iterable[int]) -> None:
        """The window sides group ``group_id``'s cascade searches and its object's shape:
        those of the fragments of ``groups``, the groups it learned from."""
        self.cascade_sides_.pop(group_id, None)
        self.cascade_aspects_.pop(group_id, None)
        grouper = self.memory.grouper
        known = {g.id for g in grouper.groups_}
        boxes = [m.bbox for h in groups if h in known for m in grouper.group(h).members
                 if m.bbox is not None]
        if not boxes:
            return
        if self.cascade_size_range is not None:
            self.cascade_sides_[group_id] = cascade_window_sides(
                boxes, self.cascade_size_range, self.cascade_params.get("margin", 0.08))
        if self.cascade_object_box:
            self.cascade_aspects_[group_id] = fragment_aspect(boxes)

    def _due(self, candidates: Iterable[int]) -> list[int]:
        """The groups due for (re)training, in the grouper's order. Only a group that
        grew can become due, so after a first look at every group (a new learner, or a
        step rolled back) only ``candidates``, the groups of this frame, are looked at:
        each look costs as many groups as the memory has."""
        grouper = self.memory.grouper
        if self._look_at_all:
            groups = grouper.groups_
        else:
            groups = grouper.groups_in_order(candidates)
        out = []
        for g in groups:
            n = len(g)
            if n < self.min_members:
                continue
            last = self.trained_at.get(g.id)
            if last is None or n >= self.retrain_growth * last:
                out.append(g.id)
        return out

    def train_group(self, group_id: int) -> ObjectModel:
        """(Re)train and store the detector of one group, and with ``cascade=True`` the
        cascade of its set (:meth:`cascade_set`), inside the current step."""
        model = self._train_keypoints(group_id)
        if self.cascade:
            self._train_cascade(self.cascade_set(group_id))
        return model

    def _train_keypoints(self, group_id: int) -> ObjectModel:
        pairs = self.memory.fragment_images(group_id)
        model = train_object(group_id, [c for c, _ in pairs], [m for _, m in pairs],
                             method=self.method, max_templates=self.max_templates)
        meta = {"templates": len(model.templates), "keypoints": model.n_keypoints}
        if self.cascade and self.cascade_link:
            self._add_links(group_id, self._find_links(group_id, [c for c, _ in pairs]))
        if self.links_.get(group_id):  # kept even when this learner does not link
            meta["links"] = sorted(self.links_[group_id])
        self.memory.put_detector(group_id, self.kind, model.to_bytes(), len(pairs), meta)
        return model

    def _find_links(self, group_id: int, crops: list[np.ndarray]) -> list[int]:
        """The groups whose keypoint detectors (those trained before this one) fire on
        this group's fragments, searched as if it had never been learned, colours close."""
        grouper = self.memory.grouper
        others = {gid: grouper.group(gid) for gid in self.detector.models if gid != group_id}
        if not others:
            return []
        exclusive, self.detector.exclusive = self.detector.exclusive, None  # all at a place
        try:
            return group_links(grouper.group(group_id), others,
                               lambda crop, gid: [d.label for d in self.detector.detect(
                                   crop, budget_ms=None, exclude=[gid])], crops=crops)
        finally:
            self.detector.exclusive = exclusive

    def _add_links(self, group_id: int, links: Iterable[int]) -> None:
        for b in links:
            self.links_.setdefault(int(group_id), set()).add(int(b))
            self.links_.setdefault(int(b), set()).add(int(group_id))

    def linked_set(self, group_id: int) -> set[int]:
        """The group and every group linked to it, directly or through others
        (:attr:`links_`)."""
        out, todo = {int(group_id)}, [int(group_id)]
        while todo:
            for b in self.links_.get(todo.pop(), ()):
                if b not in out:
                    out.add(b)
                    todo.append(b)
        return out

    def cascade_set(self, group_id: int) -> set[int]:
        """The groups whose fragments the cascade of ``group_id``'s object learns from:
        its :meth:`linked_set` (only itself with ``cascade_link=False``)."""
        return self.linked_set(group_id) if self.cascade_link else {int(group_id)}

    def cascade_owner(self, groups: Iterable[int]) -> int:
        """The group a set's cascade is stored under and its detections are labelled
        with: the set's largest group (the smallest id among equals)."""
        grouper = self.memory.grouper
        return max(groups, key=lambda g: (len(grouper.group(g)), -g))

    def _cascade_negatives(self, group_id: int, linked: set[int]) -> list[np.ndarray]:
        # the recent frames are kept in RAM only, so there are none after a restart;
        # the other objects' fragments come from the memory. Measured in
        # `bench objects --group-cascades` (docs/objects.md). The linked groups show the
        # same object: their frames (object painted black) are negatives, their
        # fragments are not.
        grouper = self.memory.grouper
        return cascade_negatives(
            self.frames_.own(sorted(linked)), self.frames_.latest(), grouper.group(group_id),
            [h for h in grouper.groups_ if h.id == group_id or h.id not in linked],
            lambda h: [c for c, _ in self.memory.fragment_images(
                h.id, limit=CASCADE_GROUP_FRAGMENTS)],
            max_distance=grouper.t_chroma)

    def _cascade_job(self, linked: set[int]) -> tuple | None:
        """The arguments of :func:`train_cascade_job` for a set of groups' one cascade,
        or None when there is nothing to tell the object from yet (no negatives)."""
        group_id = self.cascade_owner(linked)
        negatives = self._cascade_negatives(group_id, linked)
        if not negatives:  # try at the next training
            return None
        pairs = [p for h in [group_id, *sorted(linked - {group_id})]
                 for p in self.memory.fragment_images(h)]
        return [c for c, _ in pairs], [m for _, m in pairs], negatives, self.cascade_params

    def _train_cascade(self, linked: set[int]) -> bool:
        """Train the one cascade of a set of groups in this step and store it
        (:meth:`_store_cascade`)."""
        job = self._cascade_job(linked)
        result = None if job is None else train_cascade_job(*job)
        if result is None:  # out of time, or of negatives: again at the next training
            return False
        self._store_cascade(linked, *result)
        return True

    def _store_cascade(self, linked: set[int], xml: str, stats: dict,
                       n_positives: int) -> None:
        """Store a set's cascade under its :meth:`cascade_owner` and drop the cascades
        stored for its other groups (each group had its own until session 21, or
        belonged to a set since joined); loaded once the step is committed."""
        group_id = self.cascade_owner(linked)
        meta = {"kind": "opencv cascade XML", **stats, "positives": n_positives,
                "linked_groups": sorted(linked - {group_id})}
        self.memory.put_detector(group_id, CASCADE_KIND, xml.encode(), n_positives, meta)
        for h in linked - {group_id}:
            if self.memory.drop_detector(h, CASCADE_KIND):
                self._dropped_cascades.add(h)
        self._new_cascades[group_id] = (xml, linked)

    def _load_new_cascades(self) -> None:
        """Run what the committed step stored: its new cascades, without those dropped."""
        for gid in self._dropped_cascades:
            self.cascades.pop(gid, None)
            self.cascade_sides_.pop(gid, None)
            self.cascade_aspects_.pop(gid, None)
        for gid, (xml, linked) in self._new_cascades.items():
            self.cascades[gid] = self._load_cascade(xml)
            self._set_shape(gid, linked)
        self._new_cascades, self._dropped_cascades = {}, set()

    # -- cascades trained off the loop (cascade_workers) ---------------------------------
    @property
    def cascades_waiting_(self) -> list[frozenset[int]]:
        return sorted(self._waiting, key=min)

    @property
    def cascades_training_(self) -> list[frozenset[int]]:
        return [] if self._jobs is None else sorted(self._jobs.keys(), key=min)

    def _sets_without_cascade(self) -> set[frozenset[int]]:
        """The sets of groups with a keypoint detector and no stored cascade."""
        have = set(self.cascades)
        out = set()
        for gid in self.trained_at:
            linked = frozenset(self.cascade_set(gid))
            if not linked & have:
                out.add(linked)
        return out

    def _store_finished(self, done: list | None = None) -> list[frozenset[int]]:
        """Store the cascades trained off the loop since the last step (or ``done``, some
        of :meth:`BackgroundJobs.finished`), inside the current step; the keys to release
        once it is committed."""
        import warnings

        keys = []
        for linked, result, error in self._jobs.finished() if done is None else done:
            keys.append(linked)
            if error is not None:  # a worker lost: its set is queued again when it grows
                warnings.warn(f"the cascade of groups {sorted(linked)} failed to train: "
                              f"{error!r}", RuntimeWarning, stacklevel=3)
            elif result is not None:
                xml, stats, n_positives = result
                self._store_cascade(set(linked), xml, stats, n_positives)
                now = frozenset(self.cascade_set(min(linked)))
                if now != linked:  # links found meanwhile: one cascade for the new set
                    self._waiting.add(now)
        return keys

    def _send_waiting(self) -> None:
        """Give free workers the queued sets, those with the most fragments first; a
        set that overlaps one in training waits for it."""
        free = self._jobs.slots - len(self._jobs)
        if free <= 0 or not self._waiting:
            return
        grouper = self.memory.grouper
        current = {frozenset(self.cascade_set(min(w))) for w in self._waiting}
        busy = set().union(*self._jobs.keys()) if len(self._jobs) else set()
        order = sorted(current, key=lambda w: (-sum(len(grouper.group(g)) for g in w),
                                               min(w)))
        left = set()
        for linked in order:
            if free <= 0 or linked & busy:
                left.add(linked)
                continue
            job = self._cascade_job(set(linked))
            if job is None:  # no negatives yet: queued again when the set grows
                continue
            self._jobs.submit(linked, train_cascade_job, *job)
            busy |= linked
            free -= 1
        self._waiting = left

    def finish(self, wait: bool = True, progress: bool = False) -> int:
        """Store the cascades trained off the loop and stop its workers.

        Parameters
        ----------
        wait : bool, default True
            Wait for the cascades in training and train the queued ones; False stores
            those already trained and drops the rest (queued again when the memory is
            reopened).
        progress : bool, default False
            Show a progress bar while waiting.

        Returns
        -------
        int
            Cascades stored by this call, one memory step each.
        """
        if self._jobs is None:
            return 0
        from tqdm import tqdm

        n = 0
        bar = tqdm(desc="cascades", unit="cascade", disable=not progress,
                   total=len(self._jobs) + len(self._waiting))
        try:
            while True:
                if wait:
                    self._send_waiting()
                    bar.total = n + len(self._jobs) + len(self._waiting)
                    bar.refresh()
                done = self._jobs.finished(wait=None if wait and len(self._jobs) else 0.0)
                if not done:
                    break
                for item in done:  # each in a step of its own: one transaction each
                    self._new_cascades, self._dropped_cascades = {}, set()
                    with self.memory.step(info={"cascade": sorted(item[0])}):
                        self._store_finished([item])
                    self._load_new_cascades()
                    self._jobs.release([item[0]])
                    n += 1
                    bar.update(1)
        finally:
            bar.close()
            self._jobs.close()
        return n

    def __enter__(self) -> ObjectLearner:
        return self

    def __exit__(self, *exc) -> None:
        self.finish(wait=exc[0] is None)

    def detect_cascades(self, image: np.ndarray) -> list[CascadeDetection]:
        """Run every learned cascade over a frame (``cv2.CascadeClassifier``, scale step
        1.1, the window sides of :attr:`cascade_sides_`) and keep, by
        :func:`best_cascade_windows`, each object's strongest window with more than
        ``cascade_neighbours`` neighbours whose colours (over the object's box,
        :attr:`cascade_aspects_`) are close to its group's; where two objects claim one
        place, the one whose group's colours the window matches better keeps it."""
        if not self.cascades:
            return []
        # the learned groups only (a dict lookup each), not every group of the memory
        grouper = self.memory.grouper
        chroma = {gid: grouper.group(gid).chroma for gid in self.cascades}
        colour = image.ndim == 3
        raw = raw_cascade_windows(self.cascades, image, self.cascade_sides_)
        return best_cascade_windows(raw, self.cascade_neighbours, image=image, chroma=chroma,
                                    max_colour_distance=self.cascade_max_colour if colour
                                    else None, colour_share=self.cascade_colour_share,
                                    aspects=self.cascade_aspects_)

    def step(self, image: np.ndarray, image_id: str, source: str | None = None) -> StepResult:
        """Process one frame (detect, extract, group, learn) as one memory step.

        BLAS runs on one thread meanwhile (:func:`one_blas_thread`)."""
        with one_blas_thread():
            return self._step(image, image_id, source)

    def _step(self, image: np.ndarray, image_id: str, source: str | None) -> StepResult:
        from .extraction import extract_objects_scaled

        t0 = time.perf_counter()
        dets = self.detector.detect(image) if len(self.detector) else []
        cdets = self.detect_cascades(image)
        if self.keypoints_first:
            cdets = keypoints_hold_places(cdets, dets)
        t1 = time.perf_counter()
        frags = extract_objects_scaled(image, self.p, config=self.config,
                                       max_side=self.perception_side)
        t2 = time.perf_counter()
        held = False  # this frame is among the cascades' frames
        try:
            with self.memory.step(info={"image_id": image_id}):
                gids = self.memory.add_fragments(frags, image_id, source,
                                                 shape=image.shape[:2])
                if self.cascade:
                    self.frames_.add(image_id, image, [f.bbox for f in frags], gids)
                    held = True
                seen = ([{"group_id": d.label, "bbox": list(d.bbox), "inliers": d.inliers,
                          "detector": "keypoints"} for d in dets]
                        + [{"group_id": c.label, "bbox": list(c.bbox),
                            "neighbours": c.neighbours, "detector": "cascade"} for c in cdets])
                for observation in seen:
                    self.memory.add_observation("detection", observation, image_id)
                self._new_cascades, self._dropped_cascades = {}, set()
                stored = self._store_finished() if self._jobs is not None else []
                due = self._due(gids)
                self._look_at_all = False
                new_models = [self._train_keypoints(gid) for gid in due]
                sets = set()
                if self.cascade:  # after every link of this step is known: one per set
                    sets = {frozenset(self.cascade_set(gid)) for gid in due}
                    if self._jobs is None:
                        for linked in sorted(sets, key=min):
                            self._train_cascade(set(linked))
        except BaseException:
            self._look_at_all = True  # the grouper was reloaded from the file
            if held:  # its groups were rolled back with the step
                self.frames_.forget(image_id)
            raise
        # the step is committed: now the in-RAM detector may change
        for m in new_models:
            self.trained_at[m.label] = len(self.memory.grouper.group(m.label))
            if m.templates:
                self.detector.add(m)
        self._load_new_cascades()
        if self._jobs is not None:
            self._jobs.release(stored)
            self._waiting |= sets
            self._send_waiting()
        t3 = time.perf_counter()
        return StepResult(image_id, len(frags), gids, dets, [m.label for m in new_models],
                          (t1 - t0) * 1000, (t2 - t1) * 1000, (t3 - t2) * 1000, cdets)


def write_gallery(memory: Memory, out_dir, max_thumbs: int = 24, min_members: int = 1,
                  title: str = "curiosa: learned objects") -> str:
    """An HTML page of the memory's groups with PNG thumbnails of their fragments.

    Writes ``out_dir/index.html`` and ``out_dir/groups/g<id>_<k>.png`` (masked cut-outs,
    longest side at most 96 pixels); returns the page's path.
    """
    import html
    from pathlib import Path

    from .visualize import save_png

    out = Path(out_dir)
    (out / "groups").mkdir(parents=True, exist_ok=True)
    dets: dict[int, list[dict]] = {}
    for d in memory.detectors():
        dets.setdefault(d["group_id"], []).append(d)
    rows = []
    groups = [g for g in memory.groups() if g["n_members"] >= min_members]
    for g in groups:
        pairs = memory.fragment_images(g["id"])
        step = max(1, len(pairs) // max_thumbs)
        thumbs = []
        for k, (crop, mask) in enumerate(pairs[::step][:max_thumbs]):
            c = crop.copy()
            c[~mask] = 0
            s = 96.0 / max(c.shape[:2])
            if s < 1:
                c = cv2.resize(c, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
            name = f"groups/g{g['id']}_{k:03d}.png"
            save_png(out / name, c)
            thumbs.append(f'<img src="{name}">')
        lines = []
        for d in dets.get(g["id"], []):
            meta = d["meta"] or {}
            if d["kind"] == CASCADE_KIND:
                what = (f"{meta.get('stages', '?')} stages, {meta.get('weak', '?')} stumps, "
                        f"{meta.get('training_s', '?')} s")
            else:
                what = (f"{meta.get('templates', '?')} templates, "
                        f"{meta.get('keypoints', '?')} keypoints")
            lines.append(f"{html.escape(d['kind'])}: {what} (from {d['n_members']})")
        det = "<br>".join(lines) or "—"
        label = html.escape(g["label"]) if g["label"] else ""
        rows.append(f"<tr><td><b>#{g['id']}</b> {label}<br>{g['n_members']} fragment(s)"
                    f"<br><small>{det}</small></td><td>{''.join(thumbs)}</td></tr>")
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
td {{ border-bottom: 1px solid #ccc; padding: 6px; vertical-align: top; }}
td img {{ margin: 2px; border: 1px solid #999; background: #000; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{memory.n_steps} learning step(s), {len(memory.groups())} group(s)
({len(groups)} shown, largest first), {len(dets)} with a detector. Memory:
<code>{html.escape(str(memory.path))}</code></p>
<table>{''.join(rows)}</table></body></html>
"""
    path = out / "index.html"
    path.write_text(page)
    return str(path)
