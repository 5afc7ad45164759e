"""``curiosa train-attention``: evolve the attention-scale MLP on a saliency dataset."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Annotated

import typer


def _tabulate_one(args: tuple[str, str, str]) -> tuple[list[float], list[float]]:
    """Worker task: F over the p grid and the features of one image (paths in)."""
    from ..attention import tabulate_f
    from ..datasets import load_pair

    image_path, mask_path, config = args
    image, mask = load_pair(image_path, mask_path)
    f, x = tabulate_f(image, mask, config=config)
    return f.tolist(), x.tolist()


def train_attention_command(
    dataset: Annotated[
        Path, typer.Option("--dataset", "-d", help="Folder with images/ and masks/.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for weights and plots.")] = Path(
        "bench/results/attention"
    ),
    config: Annotated[str, typer.Option(help="Perception configuration.")] = "default",
    split: Annotated[str, typer.Option(help="Split to train on (the thesis: 10 %).")] = "train",
    workers: Annotated[
        int | None, typer.Option(help="Local dask worker processes (0: in this process).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Address of an existing dask scheduler.")
    ] = None,
    generations: Annotated[int, typer.Option(help="GA generations.")] = 40,
    population: Annotated[int, typer.Option(help="GA population.")] = 60,
    seed: Annotated[int, typer.Option(help="GA seed.")] = 0,
    install: Annotated[
        bool, typer.Option(help="Also install the weights into the package (used by p=None).")
    ] = False,
) -> None:
    """Train the attention-scale estimator (thesis §3.6, Algorithm 2).

    Tabulates every training image's F-measure over p = 0.20 ... 0.50 once (in parallel
    on dask), then evolves the 4-3-1 MLP's weights with the GA engine; writes
    attention.json (weights), f_table.json (the tabulated figures), fitness.png (Fig. 22)
    and summary.md to OUT.
    """
    import numpy as np

    from ..attention import P_GRID, AttentionScaleEstimator, shipped_weights_path
    from ..config import resolve_config
    from ..datasets import load_dataset
    from ..parallel import parallel_map

    resolve_config(config)  # fail early on a bad name
    ds = load_dataset(dataset).split(split)
    tasks = [(str(ds[i][0]), str(ds[i][1]), config) for i in range(len(ds))]
    t0 = time.perf_counter()
    rows = parallel_map(
        _tabulate_one, tasks, workers=workers, scheduler=scheduler, desc="tabulating F(p)"
    )
    t_table = time.perf_counter() - t0
    table = np.array([r[0] for r in rows])
    feats = np.array([r[1] for r in rows])

    from tqdm import tqdm

    bar = tqdm(total=generations + 1, desc="evolving", unit="gen")

    def tick(gen):
        bar.update(1)
        bar.set_postfix(best=f"{gen.best:.4f}")

    t1 = time.perf_counter()
    est = AttentionScaleEstimator(
        population=population, generations=generations, random_state=seed
    ).fit(feats, table, P_GRID, callback=tick)
    bar.close()
    t_ga = time.perf_counter() - t1
    p_hat = est.predict(feats)
    grid = list(np.round(P_GRID, 2))
    fixed = float(table[:, grid.index(0.4)].mean())
    best_fixed_i = int(table.mean(0).argmax())
    est.meta_ = {
        "dataset": str(dataset),
        "split": split,
        "images": len(tasks),
        "config": config,
        "train_f_fixed_p04": fixed,
        "train_f_best_fixed": float(table.mean(0).max()),
        "best_fixed_p": float(P_GRID[best_fixed_i]),
        "train_f_oracle": float(table.max(1).mean()),
        "tabulate_s": round(t_table, 2),
        "ga_s": round(t_ga, 2),
    }
    out.mkdir(parents=True, exist_ok=True)
    est.save(out / "attention.json")
    (out / "f_table.json").write_text(
        json.dumps(
            {
                "grid": grid,
                "images": [Path(t[0]).name for t in tasks],
                "f": table.round(4).tolist(),
                "features": feats.round(4).tolist(),
            }
        )
    )
    _plot_fitness(est.fitness_curve_, out / "fitness.png")
    m = est.meta_
    summary = f"""# Attention-scale estimator training

`curiosa train-attention --dataset {dataset} --split {split} --config {config}`

| | mean thesis F on the training split |
|---|---|
| fixed p = 0.4 | {m['train_f_fixed_p04']:.4f} |
| best fixed p ({m['best_fixed_p']:.2f}) | {m['train_f_best_fixed']:.4f} |
| learned p (MLP 4-3-1, GA) | {est.train_f_:.4f} |
| per-image best p (oracle, upper bound) | {m['train_f_oracle']:.4f} |

{len(tasks)} images; predicted p: min {p_hat.min():.2f}, median {np.median(p_hat):.2f},
max {p_hat.max():.2f}. Tabulating F over p = 0.20 ... 0.50: {t_table:.1f} s; GA
({population} organisms, {len(est.fitness_curve_)} generations): {t_ga:.2f} s.
Fitness curve: fitness.png (thesis Fig. 22). Test-split figures: `curiosa evaluate`.
"""
    (out / "summary.md").write_text(summary)
    if install:
        dest = shipped_weights_path()
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "attention.json", dest)
        typer.echo(f"installed weights into {dest}")
    typer.echo(
        f"train F: fixed p=0.4 {fixed:.4f}, learned {est.train_f_:.4f}, "
        f"oracle {m['train_f_oracle']:.4f}; wrote {out}"
    )


def _plot_fitness(curve: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gens = [c["index"] for c in curve]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=110)
    ax.plot(gens, [c["best"] for c in curve], label="best", lw=2)
    ax.plot(gens, [c["mean"] for c in curve], label="population mean", lw=1)
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness (mean thesis F)")
    ax.set_title("Attention-scale MLP: GA fitness (cf. thesis Fig. 22)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("train-attention")(train_attention_command)
