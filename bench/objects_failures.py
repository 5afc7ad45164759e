"""Where the extraction of ``curiosa bench objects`` fails, scene by scene.

Rebuilds the benchmark's learning scenes for a seed (``curiosa.objects_bench.bench_scenes``),
runs the full pipeline's extraction on each (``robot-mbd``, p = 0.4) and sorts every scene
by what its best fragment does with the presented object:

* whole and nothing else (>= 75 % of the object, >= 90 % of the fragment is the object);
* IoU >= 0.5 but loose (part of the object missing, or extra pixels);
* the object in no fragment;
* only a part of it (< 50 % of the object, but >= 50 % of the fragment is the object);
* merged with its neighbours (>= 50 % of the object, < 50 % of the fragment);
* both (less than half of each).

Also splits the IoU >= 0.5 rate by how close the object is to the frame's edge, and with
``--world sim`` counts the tutor sessions (one room, light and place each, a third of the
turn) by the outcome of most of their frames: a session lost to one failure costs the
detectors a third of the object's views. Writes ``bench/results/objects_failures.md``
(``objects-sim_failures.md`` with ``--world sim``: the simulator's learning sessions,
``sim_bench_scenes``); with another ``--config``, ``--seed`` or ``--learn-views`` the file
name says so (``objects-sim_failures-tabletop-seed1-views108.md``).

    .venv/bin/python bench/objects_failures.py [--seed 0] [--world sim] [--config tabletop]
        [--learn-views 108]
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

from curiosa.extraction import extract_objects
from curiosa.objects_bench import SIM_SESSIONS, bench_scenes, sim_bench_scenes
from curiosa.scenes import list_backgrounds

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
OUTCOMES = [
    ("strict", "whole and nothing else"),
    ("loose_part", "IoU >= 0.5, under 75 % of the object"),
    ("loose_extra", "IoU >= 0.5, over 10 % extra pixels"),
    ("missed", "the object in no fragment"),
    ("partial", "only a part of it (< 50 % of the object)"),
    ("merged", "merged with its neighbours (< 50 % of the fragment)"),
    ("both", "both (< 50 % of the object and of the fragment)"),
]


def outcome(fragments, target_mask: np.ndarray) -> tuple[str, float]:
    """The outcome class of one scene and the best IoU."""
    area_t = int(target_mask.sum())
    best = None
    for f in fragments:
        inter = int(np.logical_and(f.mask, target_mask).sum())
        if inter == 0:
            continue
        iou = inter / (f.area + area_t - inter)
        if best is None or iou > best[0]:
            best = (iou, inter / area_t, inter / f.area)
    if best is None:
        return "missed", 0.0
    iou, rec, prec = best
    if iou >= 0.5:
        if rec >= 0.75 and prec >= 0.9:
            return "strict", iou
        return ("loose_part" if rec < 0.75 else "loose_extra"), iou
    if rec < 0.5 and prec >= 0.5:
        return "partial", iou
    if prec < 0.5 and rec >= 0.5:
        return "merged", iou
    return "both", iou


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--coil", default=str(ROOT.parent / "shared" / "data" / "coil100"))
    ap.add_argument("--backgrounds", nargs="+", default=[
        str(ROOT.parent / "shared" / "data" / "saliency" / d) for d in ("SOD", "ECSSD")])
    ap.add_argument("--world", choices=("coil", "sim"), default="coil")
    ap.add_argument("--config", default="robot-mbd", help="perception configuration")
    ap.add_argument("--learn-views", type=int, default=18, help="learning frames per object")
    args = ap.parse_args()
    if args.learn_views < SIM_SESSIONS:
        ap.error(f"--learn-views must be at least {SIM_SESSIONS}, got {args.learn_views}")
    if args.world == "coil":
        _, learned, _, scenes, _, _ = bench_scenes(args.coil, args.backgrounds, 20, args.seed,
                                                   learn_views=args.learn_views)
    else:
        photos = [str(b[0]) for r in args.backgrounds for b in list_backgrounds(r)]
        _, learned, _, scenes, _, _ = sim_bench_scenes(photos, 20, 20, args.seed,
                                                       n_negatives=0,
                                                       learn_views=args.learn_views)
    counts: Counter = Counter()
    edge: Counter = Counter()
    sessions: dict[tuple[int, int], Counter] = {}
    per_session = args.learn_views // SIM_SESSIONS
    for k, (s, lab) in enumerate(tqdm(scenes, desc="extracting", unit="scene")):
        t = s.objects[0]
        kind, iou = outcome(extract_objects(s.image, 0.4, config=args.config), t.mask)
        counts[kind] += 1
        # scenes come object by object, each object's sessions in turn
        sessions.setdefault((lab, (k % args.learn_views) // per_session), Counter())[kind] += 1
        x, y, w, h = t.bbox
        hh, ww = s.image.shape[:2]
        gap = min(x, y, ww - x - w, hh - y - h)
        where = "touches the edge (<= 2 px)" if gap <= 2 else (
            "near the edge (3-15 px)" if gap <= 15 else "inside")
        edge[(where, iou >= 0.5)] += 1
    n = len(scenes)
    flags = "".join([" --world sim" if args.world == "sim" else "",
                     f" --seed {args.seed}" if args.seed else "",
                     f" --config {args.config}" if args.config != "robot-mbd" else "",
                     f" --learn-views {args.learn_views}" if args.learn_views != 18 else ""])
    lines = [
        "# Where the extraction fails (`curiosa bench objects"
        + (" --world sim" if args.world == "sim" else "") + "` learning scenes)",
        "",
        f"Seed {args.seed}: {n} learning scenes of {len(learned)} objects, `{args.config}`, "
        "p = 0.4; the best fragment of each scene (by IoU with the presented object). "
        f"Produced by `.venv/bin/python bench/objects_failures.py{flags}`.",
        "",
        "| outcome | scenes | share |",
        "|---|---:|---:|",
    ]
    for key, label in OUTCOMES:
        lines.append(f"| {label} | {counts[key]} | {100.0 * counts[key] / n:.1f} % |")
    lines += ["", "| where the object is | scenes | IoU >= 0.5 |", "|---|---:|---:|"]
    for where in ("touches the edge (<= 2 px)", "near the edge (3-15 px)", "inside"):
        tot = edge[(where, True)] + edge[(where, False)]
        ok = 100.0 * edge[(where, True)] / max(tot, 1)
        lines.append(f"| {where} | {tot} | {ok:.1f} % |")
    if args.world == "sim":
        by_major = Counter(c.most_common(1)[0][0] for c in sessions.values())
        lines += ["", f"Tutor sessions ({len(sessions)}: {SIM_SESSIONS} per object, "
                  f"{per_session} frames each) by the outcome of most of their frames:", "",
                  "| outcome of most frames | sessions |", "|---|---:|"]
        lines += [f"| {label} | {by_major[key]} |" for key, label in OUTCOMES]
        lost = sorted(key for key, c in sessions.items()
                      if c.most_common(1)[0][0] not in ("strict", "loose_part", "loose_extra"))
        lines += ["", "Sessions lost (object, session): "
                  + (", ".join(f"{o}/{q}" for o, q in lost) or "none")]
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = "objects_failures" if args.world == "coil" else "objects-sim_failures"
    tag = "".join([f"-{args.config}" if args.config != "robot-mbd" else "",
                   f"-seed{args.seed}" if args.seed else "",
                   f"-views{args.learn_views}" if args.learn_views != 18 else ""])
    out = RESULTS / f"{stem}{tag}.md"
    out.write_text("\n".join(lines) + "\n")
    print(out.read_text())


if __name__ == "__main__":
    main()
