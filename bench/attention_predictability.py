"""Can anything we measure on an image predict its best attention scale p?

Reads the F(p) table that ``curiosa train-attention`` wrote for ECSSD's training split
(bench/results/attention/f_table.json), describes every image by the estimator's four
segment-size features and by six features of its extraction at p = 0.4, and picks each
image's p by leave-one-out k-nearest neighbours (the p that maximises the mean F(p) curve
of its k nearest other images). Writes bench/results/attention/predictability.md.

    .venv/bin/python bench/attention_predictability.py [--data ../shared/data/saliency/ECSSD]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

import curiosa

RESULTS = Path(__file__).parent / "results" / "attention"


def extraction_features(path: Path) -> list[float]:
    img = curiosa.load_image(path)
    ex = curiosa.extract(img, 0.4)
    h, w = img.shape[:2]
    union = np.zeros((h, w), bool)
    for f in ex.fragments:
        union |= f.mask
    largest = max((f.area for f in ex.fragments), default=0) / (h * w)
    extent = max((max(f.bbox[2] / w, f.bbox[3] / h) for f in ex.fragments), default=0.0)
    return [union.mean(), len(ex.fragments), largest, extent, ex.saliency.mean(),
            ex.selected.mean()]


def loo_knn(x: np.ndarray, f: np.ndarray, k: int) -> float:
    xs = (x - x.mean(0)) / (x.std(0) + 1e-9)
    got = []
    for i in range(len(f)):
        d = ((xs - xs[i]) ** 2).sum(1)
        d[i] = np.inf
        got.append(f[i, f[np.argsort(d)[:k]].mean(0).argmax()])
    return float(np.mean(got))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="../shared/data/saliency/ECSSD")
    args = ap.parse_args()
    table = json.loads((RESULTS / "f_table.json").read_text())
    grid, f = np.array(table["grid"]), np.array(table["f"])
    images = Path(args.data) / "images"
    ext = np.array([extraction_features(images / n) for n in tqdm(table["images"])])
    sets = {
        "segment-size histogram (the estimator's 4 inputs)": np.array(table["features"]),
        "extraction at p = 0.4 (area, fragments, largest, extent, mean map, selected)": ext,
        "both": np.hstack([np.array(table["features"]), ext]),
    }
    fixed = float(f[:, np.argmin(abs(grid - 0.4))].mean())
    best = grid[f.argmax(1)]
    lines = [
        "# Is the best attention scale predictable?",
        "",
        "`.venv/bin/python bench/attention_predictability.py` on ECSSD's training split "
        f"({len(f)} images, F(p) from `f_table.json`, p = {grid.min():.2f} ... {grid.max():.2f}).",
        "",
        f"- fixed p = 0.4: F = {fixed:.4f}; per-image best p (oracle): "
        f"F = {f.max(1).mean():.4f} (+{100 * (f.max(1).mean() / fixed - 1):.1f} %).",
        f"- best p per image: quartiles {np.percentile(best, 25):.2f} / "
        f"{np.median(best):.2f} / {np.percentile(best, 75):.2f}.",
        "",
        "Leave-one-out k-nearest-neighbour choice of p (mean thesis F):",
        "",
        "| features | k = 10 | k = 20 | k = 40 |",
        "|---|---|---|---|",
    ]
    for name, x in sets.items():
        lines.append(f"| {name} | " + " | ".join(f"{loo_knn(x, f, k):.4f}" for k in (10, 20, 40))
                     + " |")
    lines += ["", "Correlation of each extraction feature with the best p: " + ", ".join(
        f"{np.corrcoef(ext[:, j], best)[0, 1]:+.2f}" for j in range(ext.shape[1])) + "."]
    (RESULTS / "predictability.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
