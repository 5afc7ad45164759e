"""Choosing the parameters the thesis leaves open, on a training split only (spec §2–4,
§11; issue: "a documented search whose figures are kept").

The search is coordinate ascent: starting from a configuration, each parameter in turn
is set to every value of its candidate list while the others stay fixed, and the value
with the best mean thesis F (Eq. 12, alpha = 0.5) over the training images is kept;
the sweep is repeated ``rounds`` times. Every evaluated configuration and its score is
recorded, so the choice can be audited (``bench/results/fit-*.json``).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from .config import PerceptionConfig, resolve_config

#: Candidate values per parameter for the default configuration.
DEFAULT_SPACE: dict[str, list[Any]] = {
    "delta": [8.0, 10.0, 12.0, 15.0, 20.0, 25.0],
    "merge": [0.25, 0.5, 1.0],
    "a": [0.0, 0.05, 0.1, 0.2],
    "b": [0.25, 0.4, 0.55],
    "c": [0.6, 0.8, 0.9, 1.0],
    "min_size": [0.0, 0.0005, 0.001, 0.002],
    "grey_chroma": [0.0, 2.0, 4.0, 6.0, 8.0],
    "bins": [8, 16, 32],
    "eq5": ["spec", "printed"],
    "surround": ["clip", "reflect"],
    "contrast": ["mean", "border"],
    "center_prior": [0.0, 0.2, 0.25, 0.3, 0.4],
    "barrier": [0.0, 1.0, 1.5, 2.0],
    "barrier_grid": [40, 50, 64],
    "enhance": [0.0, 10.0, 20.0, 40.0],
    "t_s": [1.1, 1.2, 1.25, 1.4, 1.55, 1.7, 2.0],
    "border_cut": [0.2, 0.3, 0.5, 1.0],
}

#: For the thesis configuration only what the thesis leaves open is searched: delta,
#: a, b, c, the histogram bins, the scaling before Eq. 6 and the Eq. 5 variant
#: (t_S and t_var are printed in the thesis and stay).
THESIS_SPACE: dict[str, list[Any]] = {
    "delta": [5.0, 10.0, 15.0, 20.0, 30.0],
    "a": [0.0, 0.05, 0.1, 0.2],
    "b": [0.25, 0.4, 0.55],
    "c": [0.6, 0.8, 1.0],
    "bins": [8, 16, 32],
    "scaling": ["fixed", "max"],
    "eq5": ["spec", "printed"],
}


#: The fields each cached intermediate depends on (every other field only changes the
#: selection).
SEGMENTATION_FIELDS = (
    "delta", "a", "b", "c", "compare", "min_size", "merge", "grey_chroma",
)
SALIENCY_FIELDS = (
    "bins", "eq5", "scaling", "stride", "surround", "smooth", "contrast", "center_prior",
    "barrier", "barrier_grid", "enhance",
)


def score_configs(
    task: tuple[str, str, list[dict], float],
) -> list[float]:
    """Worker task: thesis F of one image under each configuration (dicts of fields)."""
    from .color import sirgb_and_saturation
    from .datasets import load_pair
    from .extraction import fragments_from_map
    from .metrics import thesis_prf
    from .saliency import saliency_from_channels
    from .segmentation import segment_channels

    image_path, mask_path, configs, p = task
    image, mask = load_pair(image_path, mask_path)
    theta, phi, lum, sat = sirgb_and_saturation(image)
    seg_cache: dict[tuple, np.ndarray] = {}
    sal_cache: dict[tuple, np.ndarray] = {}
    out = []
    for fields in configs:
        cfg = PerceptionConfig(**fields)
        seg_key = tuple(fields[k] for k in SEGMENTATION_FIELDS)
        if seg_key not in seg_cache:
            seg_cache[seg_key] = segment_channels(theta, phi, lum, cfg)
        labels = seg_cache[seg_key]
        sal_key = tuple(fields[k] for k in SALIENCY_FIELDS)
        if sal_key not in sal_cache:
            sal_cache[sal_key] = saliency_from_channels(theta, phi, lum, sat, p, cfg)[0]
        sal = sal_cache[sal_key]
        frags, _ = fragments_from_map(image, labels, sal, cfg)
        pred = np.zeros(mask.shape, bool)
        for f in frags:
            pred |= f.mask
        out.append(thesis_prf(pred, mask).f)
    return out


def coordinate_search(
    pairs: list[tuple[str, str]],
    start: str | PerceptionConfig = "default",
    space: dict[str, list[Any]] | None = None,
    rounds: int = 2,
    p: float = 0.4,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    skip: tuple[str, ...] = (),
) -> dict:
    """Coordinate ascent over ``space`` from ``start``; returns the record of the search.

    Returns
    -------
    dict with ``best`` (the chosen fields), ``best_f``, ``start_f``, ``steps`` (every
    parameter sweep with its candidate values and scores), ``images``, ``seconds``.
    """
    from .parallel import dask_client, parallel_map

    base = resolve_config(start)
    if space is None:
        space = THESIS_SPACE if base.compare == "pixel" else DEFAULT_SPACE
    space = {k: v for k, v in space.items() if k not in skip}
    t0 = time.perf_counter()
    with dask_client(workers, scheduler) as client:

        def evaluate(candidates: list[dict], label: str) -> np.ndarray:
            tasks = [(img, msk, candidates, p) for img, msk in pairs]
            rows = parallel_map(score_configs, tasks, client=client, workers=workers,
                                desc=label, progress=progress)
            return np.asarray(rows).mean(axis=0)

        return _search(base, space, rounds, evaluate, pairs, p, t0)


def _search(base, space, rounds, evaluate, pairs, p, t0) -> dict:
    current = asdict(base)
    steps = []
    start_f = float(evaluate([current], "start")[0])
    best_f = start_f
    for r in range(rounds):
        changed = False
        for name, values in space.items():
            cands = []
            for v in values:
                trial = dict(current, **{name: v})
                try:
                    PerceptionConfig(**trial)
                except Exception:  # e.g. a > b: not a valid combination
                    continue
                cands.append(trial)
            scores = evaluate(cands, f"round {r + 1}: {name}")
            k = int(np.argmax(scores))
            steps.append(
                {
                    "round": r + 1,
                    "parameter": name,
                    "values": [c[name] for c in cands],
                    "f": [round(float(s), 5) for s in scores],
                    "chosen": cands[k][name],
                }
            )
            if scores[k] > best_f + 1e-6 and cands[k][name] != current[name]:
                current = cands[k]
                best_f = float(scores[k])
                changed = True
        if not changed:
            break
    return {
        "start": asdict(base),
        "start_f": start_f,
        "best": current,
        "best_f": best_f,
        "steps": steps,
        "images": len(pairs),
        "p": p,
        "seconds": round(time.perf_counter() - t0, 1),
    }


def write_search(record: dict, out: Path, name: str) -> tuple[Path, Path]:
    """Write the search as JSON and as a markdown table; returns both paths."""
    out.mkdir(parents=True, exist_ok=True)
    js = out / f"fit-{name}.json"
    js.write_text(json.dumps(record, indent=1))
    lines = [
        f"# Parameter search: {name}",
        "",
        f"Coordinate ascent on {record['images']} training images, p = {record['p']}, "
        f"{record['seconds']} s. Mean thesis F: start {record['start_f']:.4f} -> "
        f"chosen {record['best_f']:.4f}.",
        "",
        "| round | parameter | values (mean F) | chosen |",
        "|---|---|---|---|",
    ]
    for s in record["steps"]:
        vals = ", ".join(f"{v}: {f:.4f}" for v, f in zip(s["values"], s["f"], strict=True))
        lines.append(f"| {s['round']} | {s['parameter']} | {vals} | {s['chosen']} |")
    changed = {k: v for k, v in record["best"].items() if record["start"][k] != v}
    lines += ["", f"Changed from the start: `{changed}`" if changed else "No change."]
    md = out / f"fit-{name}.md"
    md.write_text("\n".join(lines) + "\n")
    return js, md


def apply(record: dict) -> PerceptionConfig:
    """The configuration a search chose."""
    return replace(resolve_config("default"), **record["best"])
