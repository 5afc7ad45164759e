"""Regenerate tests/fixtures/golden.json after a deliberate change of the defaults:

    .venv/bin/python tests/make_golden.py

The regression test compares the pipeline's output on the fixture images with it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import curiosa

FIX = Path(__file__).parent / "fixtures"


def thesis_f(pred: np.ndarray, gt: np.ndarray, alpha: float = 0.5) -> float:
    tp = float((pred & gt).sum())
    if pred.sum() == 0 or tp == 0:
        return 0.0
    p, r = tp / pred.sum(), tp / gt.sum()
    return (1 + alpha) * p * r / (alpha * p + r)


def measure() -> dict:
    out = {}
    for path in sorted((FIX / "images").iterdir()):
        img = curiosa.load_image(path)
        gt = curiosa.load_image(FIX / "masks" / f"{path.stem}.png")[..., 0] >= 128
        rec = {}
        for config in ("default", "thesis"):
            ex = curiosa.extract(img, 0.4, config=config)
            pred = np.zeros(gt.shape, bool)
            for f in ex.fragments:
                pred |= f.mask
            rec[config] = {
                "fragments": len(ex.fragments),
                "segments": int(ex.labels.max()) + 1,
                "f": round(thesis_f(pred, gt), 4),
                "saliency_mean": round(float(ex.saliency.mean()), 4),
                "saliency_on_object": round(float(ex.saliency[gt].mean()), 4),
                "saliency_off_object": round(float(ex.saliency[~gt].mean()), 4),
            }
        out[path.name] = rec
    return out


if __name__ == "__main__":
    (FIX / "golden.json").write_text(json.dumps(measure(), indent=1) + "\n")
    print("wrote", FIX / "golden.json")
