"""``curiosa fit-params``: choose the open parameters on a training split."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def fit_params_command(
    dataset: Annotated[Path, typer.Option("--dataset", "-d", help="images/ + masks/ folder.")],
    config: Annotated[
        str, typer.Option(help="Start configuration, also the search space: default|thesis.")
    ] = "default",
    split: Annotated[str, typer.Option(help="Split searched (never the test split).")] = "train",
    rounds: Annotated[int, typer.Option(help="Sweeps over all parameters.")] = 2,
    limit: Annotated[int | None, typer.Option(help="Use only the first N images.")] = None,
    p: Annotated[float, typer.Option(help="Attention scale during the search.")] = 0.4,
    out: Annotated[Path, typer.Option(help="Folder for the figures.")] = Path("bench/results"),
    workers: Annotated[int | None, typer.Option(help="Local dask workers (0: in-process).")] = None,
    scheduler: Annotated[str | None, typer.Option(help="Existing dask scheduler.")] = None,
    skip: Annotated[
        str, typer.Option(help="Comma-separated parameters to keep as they are.")
    ] = "",
) -> None:
    """Coordinate ascent over the parameters the thesis leaves open (delta, a, b, c,
    bins, Eq. 5 variant, scaling, thresholds ...), scored by the mean thesis F on the
    training split; writes fit-CONFIG.json and fit-CONFIG.md with every figure."""
    from ..datasets import load_dataset
    from ..errors import ParameterError
    from ..fitting import coordinate_search, write_search

    if split == "test":
        raise ParameterError("fit-params never searches the test split; use --split train")
    ds = load_dataset(dataset).split(split)
    if limit:
        ds = ds.head(limit)
    pairs = [(str(ds[i][0]), str(ds[i][1])) for i in range(len(ds))]
    skipped = tuple(s.strip() for s in skip.split(",") if s.strip())
    record = coordinate_search(pairs, config, rounds=rounds, p=p, workers=workers,
                               scheduler=scheduler, skip=skipped)
    record["skipped"] = list(skipped)
    record["dataset"] = str(dataset)
    record["split"] = split
    js, md = write_search(record, out, config)
    typer.echo(f"mean F {record['start_f']:.4f} -> {record['best_f']:.4f}; wrote {md}")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("fit-params")(fit_params_command)
