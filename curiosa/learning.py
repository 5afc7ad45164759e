"""The on-line object-learning loop of Fig. 9 (thesis §3.2, §3.5; spec §7–8).

For every frame:

1. **direct detection** — the keypoint detectors of the objects learned so far look for
   them in the whole frame, salient or not (Fig. 9's bottom arrow);
2. **extraction** — the salient objects are cut out (:func:`curiosa.extract_objects`);
3. **grouping** — the fragments join groups (Algorithm 1, :mod:`curiosa.grouping`);
4. **learning** — every group that has reached ``min_members`` fragments gets a keypoint
   detector trained from its fragments, retrained whenever the group has grown by the
   factor ``retrain_growth`` since the last training.

Steps 2–4 of one frame and the detections of step 1 are one transaction of the
long-term memory (:meth:`curiosa.memory.Memory.step`).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .detectors.keypoints import Detection, KeypointDetector, ObjectModel, train_object
from .errors import ParameterError
from .memory import Memory

__all__ = ["ObjectLearner", "StepResult"]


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


def cascade_trainer():
    """HOOK for the Viola–Jones cascade (``curiosa.detectors.cascade``, issue 4 item 3).

    Returns the module's ``train_cascade(fragments, masks, negatives, **params)`` function
    (returning a trainer with ``to_xml_string()``) when that module exists, else None. The
    learning loop uses it only when asked (``cascade=True``); nothing else here depends on
    its presence. Positives: the group's stored fragments; negatives: the most recent
    source frames of the group with the fragment's box painted black (thesis §3.5.2.2).
    """
    try:
        from .detectors import cascade
    except ImportError:
        return None
    return getattr(cascade, "train_cascade", None)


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
        Also train a Viola–Jones cascade per group through :func:`cascade_trainer` (an
        error when that trainer is not installed).
    """

    def __init__(self, memory: Memory, min_members: int = 5, method: str = "sift",
                 retrain_growth: float = 1.5, max_templates: int = 18, p: float | None = 0.4,
                 config: str = "robot-mbd", budget_ms: float | None = 33.0,
                 cascade: bool = False, threads: int = 2) -> None:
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
        self.cascade = cascade
        if cascade and cascade_trainer() is None:
            raise ParameterError("cascade=True but curiosa.detectors.cascade.train_cascade "
                                 "is not available")
        self.detector = KeypointDetector(method, budget_ms=budget_ms, threads=threads)
        self._negatives: dict[int, deque] = {}  # cascade only: recent blacked-out frames
        self.trained_at: dict[int, int] = {}
        for row in memory.detectors(self.kind):
            self.detector.add(ObjectModel.from_bytes(row["data"]))
            self.trained_at[row["group_id"]] = row["n_members"]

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
        if self.cascade:  # HOOK: Viola–Jones cascade, see cascade_trainer()
            train_cascade = cascade_trainer()
            negatives = list(self._negatives.get(group_id, ())) or None
            cascade = train_cascade([c for c, _ in pairs], [m for _, m in pairs], negatives)
            xml = cascade.to_xml_string()
            self.memory.put_detector(group_id, "cascade-opencv-xml", xml.encode(), len(pairs),
                                     {"kind": "opencv cascade XML"})
        return model

    def step(self, image: np.ndarray, image_id: str, source: str | None = None) -> StepResult:
        """Process one frame (detect, extract, group, learn) as one memory step."""
        from .extraction import extract_objects

        t0 = time.perf_counter()
        dets = self.detector.detect(image) if len(self.detector) else []
        t1 = time.perf_counter()
        frags = extract_objects(image, self.p, config=self.config)
        t2 = time.perf_counter()
        new_models: list[ObjectModel] = []
        with self.memory.step(info={"image_id": image_id}):
            gids = self.memory.add_fragments(frags, image_id, source, shape=image.shape[:2])
            if self.cascade:
                for f, gid in zip(frags, gids, strict=True):
                    x, y, w, h = f.bbox
                    neg = image.copy()
                    neg[y : y + h, x : x + w] = 0
                    self._negatives.setdefault(gid, deque(maxlen=20)).append(neg)
            for d in dets:
                self.memory.add_observation(
                    "detection",
                    {"group_id": d.label, "bbox": list(d.bbox), "inliers": d.inliers},
                    image_id,
                )
            for gid in self._due():
                model = self.train_group(gid)
                new_models.append(model)
        # the step is committed: now the in-RAM detector may change
        for m in new_models:
            self.trained_at[m.label] = len(self.memory.grouper.group(m.label))
            if m.templates:
                self.detector.add(m)
        t3 = time.perf_counter()
        return StepResult(image_id, len(frags), gids, dets, [m.label for m in new_models],
                          (t1 - t0) * 1000, (t2 - t1) * 1000, (t3 - t2) * 1000)


def write_gallery(memory: Memory, out_dir, max_thumbs: int = 24, min_members: int = 1,
                  title: str = "curiosa: learned objects") -> str:
    """An HTML page of the memory's groups with PNG thumbnails of their fragments.

    Writes ``out_dir/index.html`` and ``out_dir/groups/g<id>_<k>.png`` (masked cut-outs,
    longest side at most 96 pixels); returns the page's path.
    """
    import html
    from pathlib import Path

    import cv2

    from .visualize import save_png

    out = Path(out_dir)
    (out / "groups").mkdir(parents=True, exist_ok=True)
    dets = {d["group_id"]: d for d in memory.detectors()}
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
        d = dets.get(g["id"])
        det = "—"
        if d is not None:
            meta = d["meta"] or {}
            det = (f"{html.escape(d['kind'])}: {meta.get('templates', '?')} templates, "
                   f"{meta.get('keypoints', '?')} keypoints (from {d['n_members']})")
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
({len(groups)} shown, largest first), {len(dets)} detector(s). Memory:
<code>{html.escape(str(memory.path))}</code></p>
<table>{''.join(rows)}</table></body></html>
"""
    path = out / "index.html"
    path.write_text(page)
    return str(path)
