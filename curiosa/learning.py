"""The on-line object-learning loop of Fig. 9 (thesis §3.2, §3.5; spec §7–8).

For every frame:

1. **direct detection** — the keypoint detectors of the objects learned so far look for
   them in the whole frame, salient or not (Fig. 9's bottom arrow), and so do their
   Viola–Jones cascades when the learner trains them (``cascade=True``);
2. **extraction** — the salient objects are cut out (:func:`curiosa.extract_objects`);
3. **grouping** — the fragments join groups (Algorithm 1, :mod:`curiosa.grouping`);
4. **learning** — every group that has reached ``min_members`` fragments gets a keypoint
   detector trained from its fragments (and, with ``cascade=True``, a cascade whose
   negatives are the group's recent frames with the object painted black and other recent
   frames with everything cut from them painted black), retrained
   whenever the group has grown by the factor ``retrain_growth`` since the last training.

Steps 2–4 of one frame and the detections of step 1 are one transaction of the
long-term memory (:meth:`curiosa.memory.Memory.step`).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np

from .detectors.keypoints import Detection, KeypointDetector, ObjectModel, train_object
from .errors import ParameterError
from .memory import Memory

__all__ = ["CascadeDetection", "LOOP_CASCADE_PARAMS", "ObjectLearner", "StepResult",
           "load_cascade"]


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

    Positives: the group's stored fragments; negatives: the most recent source frames of
    the group with the fragment's box painted black (thesis §3.5.2.2), and the fragments
    of other groups (other objects). The learning loop trains one only when asked
    (``cascade=True``).
    """
    from .detectors.cascade import train_cascade

    return train_cascade


#: Kind under which a group's cascade is stored in the memory.
CASCADE_KIND = "cascade-opencv-xml"

#: Recent frames (all cut-outs painted black) kept as every cascade's extra negatives.
CASCADE_OTHER_FRAMES = 60

#: Fragments taken from each other-object group as a cascade's negatives.
CASCADE_GROUP_FRAGMENTS = 5


def other_object_groups(group, groups, min_members: int = 2, max_distance: float = 0.35):
    """The groups (of ``groups``, ``min_members`` fragments or more) taken for other
    objects when training ``group``'s cascade: those whose chromaticity histogram is
    farther from ``group``'s than the grouping's own threshold (histogram-intersection
    distance ``max_distance``). An object seen in several tutor sessions often forms
    several groups, which split on texture uniformity or shape rather than colour; so
    same-coloured groups are left out of the negatives."""
    gc = group.chroma
    return [h for h in groups if h.id != group.id and len(h) >= min_members
            and 1.0 - float(np.minimum(gc, h.chroma).sum()) >= max_distance]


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

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the bounding box."""
        x, y, w, h = self.bbox
        return (x + w / 2.0, y + h / 2.0)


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
        are loaded, so a reopened memory recognises what it learned before.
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
    threads : int, default 2
        Threads of the keypoint matching.

    Attributes
    ----------
    detector : KeypointDetector
        The keypoint detectors of the learned objects.
    cascades : dict of int to cv2.CascadeClassifier
        The cascades of the learned objects, by group id (empty unless ``cascade``).
    trained_at : dict of int to int
        Members of each group when its detector was last trained.
    """

    def __init__(self, memory: Memory, min_members: int = 5, method: str = "sift",
                 retrain_growth: float = 1.5, max_templates: int = 18, p: float | None = 0.4,
                 config: str = "robot-mbd", budget_ms: float | None = 33.0,
                 cascade: bool = False, cascade_params: dict | None = None,
                 threads: int = 2) -> None:
        if min_members < 1:
            raise ParameterError(f"min_members must be >= 1, got {min_members!r}")
        if retrain_growth <= 1.0:
            raise ParameterError(f"retrain_growth must be > 1, got {retrain_growth!r}")
        self.memory = memory
        self.min_members = int(min_members)
        self.method = method
        self.kind = f"keypoints-{method}"
        self.retrain_growth = float(retrain_growth)
        self.max_templates = int(max_templates)
        self.p = p
        self.config = config
        self.cascade = bool(cascade)
        self.cascade_params = {**LOOP_CASCADE_PARAMS, **(cascade_params or {})}
        if self.cascade:
            from .detectors.cascade import CascadeTrainer

            try:  # unknown or invalid parameters are named now, not after a minute
                CascadeTrainer(**self.cascade_params)._check_params()
            except TypeError as exc:
                raise ParameterError(f"cascade_params: {exc}") from None
        self.detector = KeypointDetector(method, budget_ms=budget_ms, threads=threads)
        self._negatives: dict[int, deque] = {}  # cascade only: recent blacked-out frames
        # cascade only: recent frames with every fragment painted black (unlabelled frames
        # may show any object; only what was cut out can be removed)
        self._background: deque = deque(maxlen=CASCADE_OTHER_FRAMES)
        self._new_cascades: dict[int, str] = {}  # trained in this step, loaded after it
        self.trained_at: dict[int, int] = {}
        for row in memory.detectors(self.kind):
            self.detector.add(ObjectModel.from_bytes(row["data"]))
            self.trained_at[row["group_id"]] = row["n_members"]
        self.cascades: dict[int, cv2.CascadeClassifier] = {}
        if self.cascade:
            for row in memory.detectors(CASCADE_KIND):
                try:
                    self.cascades[row["group_id"]] = load_cascade(row["data"])
                except ParameterError:
                    raise ParameterError(
                        f"{memory.path}: the stored cascade of group {row['group_id']} "
                        "cannot be read by OpenCV"
                    ) from None

    def _due(self) -> list[int]:
        out = []
        for g in self.memory.grouper.groups_:
            n = len(g)
            if n < self.min_members:
                continue
            last = self.trained_at.get(g.id)
            if last is None or n >= self.retrain_growth * last:
                out.append(g.id)
        return out

    def train_group(self, group_id: int) -> ObjectModel:
        """(Re)train and store the detector of one group (inside the current step)."""
        pairs = self.memory.fragment_images(group_id)
        model = train_object(group_id, [c for c, _ in pairs], [m for _, m in pairs],
                             method=self.method, max_templates=self.max_templates)
        meta = {"templates": len(model.templates), "keypoints": model.n_keypoints}
        self.memory.put_detector(group_id, self.kind, model.to_bytes(), len(pairs), meta)
        if self.cascade:
            self._train_cascade(group_id, pairs)
        return model

    def _cascade_negatives(self, group_id: int) -> list[np.ndarray]:
        # the thesis's negatives: the group's recent source frames with the object painted
        # black; other recent frames with all their cut-outs painted black (both kept in
        # RAM only, so none after a restart); and the fragments of the groups of other
        # colours, the other objects (same-coloured groups are often the same object seen
        # in another session). Measured in `bench objects --group-cascades` (README).
        negs = list(self._negatives.get(group_id, ())) + list(self._background)
        g = self.memory.grouper.group(group_id)
        for h in other_object_groups(g, self.memory.grouper.groups_):
            negs += [c for c, _ in self.memory.fragment_images(h.id,
                                                               limit=CASCADE_GROUP_FRAGMENTS)]
        return negs

    def _train_cascade(self, group_id: int, pairs) -> bool:
        negatives = self._cascade_negatives(group_id)
        if not negatives:  # nothing to tell the object from yet: try at the next training
            return False
        trainer = cascade_trainer()(
            [c for c, _ in pairs], [m for _, m in pairs], negatives, **self.cascade_params
        )
        xml = trainer.to_xml_string()
        meta = {"kind": "opencv cascade XML", "stages": len(trainer.stages_),
                "weak": sum(len(st) for st, _ in trainer.stages_),
                "training_s": round(trainer.training_time_, 1),
                "negative_images": trainer.n_negative_images_}
        self.memory.put_detector(group_id, CASCADE_KIND, xml.encode(), len(pairs), meta)
        self._new_cascades[group_id] = xml
        return True

    def detect_cascades(self, image: np.ndarray) -> list[CascadeDetection]:
        """Run every learned cascade over a frame: ``cv2.CascadeClassifier`` (scale step
        1.1, 3 neighbours), keeping each object's best window (the highest final-stage
        score), since an object is in a frame at most once."""
        if not self.cascades:
            return []
        g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        out = []
        for gid, cc in self.cascades.items():
            boxes, _, weights = cc.detectMultiScale3(g, 1.1, 3, outputRejectLevels=True)
            boxes = np.asarray(boxes).reshape(-1, 4)
            if len(boxes):
                best = int(np.argmax(np.asarray(weights).ravel()))
                out.append(CascadeDetection(gid, tuple(int(v) for v in boxes[best])))
        return out

    def step(self, image: np.ndarray, image_id: str, source: str | None = None) -> StepResult:
        """Process one frame (detect, extract, group, learn) as one memory step."""
        from .extraction import extract_objects

        t0 = time.perf_counter()
        dets = self.detector.detect(image) if len(self.detector) else []
        cdets = self.detect_cascades(image)
        t1 = time.perf_counter()
        frags = extract_objects(image, self.p, config=self.config)
        t2 = time.perf_counter()
        new_models: list[ObjectModel] = []
        with self.memory.step(info={"image_id": image_id}):
            gids = self.memory.add_fragments(frags, image_id, source, shape=image.shape[:2])
            if self.cascade:
                bg = image.copy()
                for f, gid in zip(frags, gids, strict=True):
                    x, y, w, h = f.bbox
                    neg = image.copy()
                    neg[y : y + h, x : x + w] = 0
                    bg[y : y + h, x : x + w] = 0
                    self._negatives.setdefault(gid, deque(maxlen=20)).append(neg)
                self._background.append(bg)
            for d in dets:
                self.memory.add_observation(
                    "detection",
                    {"group_id": d.label, "bbox": list(d.bbox), "inliers": d.inliers,
                     "detector": "keypoints"},
                    image_id,
                )
            for c in cdets:
                self.memory.add_observation(
                    "detection",
                    {"group_id": c.label, "bbox": list(c.bbox), "detector": "cascade"},
                    image_id,
                )
            self._new_cascades = {}
            for gid in self._due():
                model = self.train_group(gid)
                new_models.append(model)
        # the step is committed: now the in-RAM detector may change
        for m in new_models:
            self.trained_at[m.label] = len(self.memory.grouper.group(m.label))
            if m.templates:
                self.detector.add(m)
        for gid, xml in self._new_cascades.items():
            self.cascades[gid] = load_cascade(xml)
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
