"""``curiosa extract``: salient objects of images, written as pictures, JSON and HTML."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer


def extract_command(
    images: Annotated[
        list[Path], typer.Argument(help="Image files and/or folders of images.", show_default=False)
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the results.")] = Path(
        "extraction"
    ),
    p: Annotated[
        float | None,
        typer.Option(
            "--p",
            help="Visual attention scale in (0, 1]: centre window side as a fraction of the "
            "long side. Omit to let the learned estimator choose per image (when installed; "
            "0.4 otherwise).",
        ),
    ] = None,
    config: Annotated[
        str, typer.Option(help="Parameter set: 'default' or 'thesis' (the 2012 algorithms).")
    ] = "default",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Find the salient objects in IMAGES.

    Writes per image NAME_saliency.png (the map), NAME_segments.png (segmentation in false
    colour), NAME_overlay.png (objects outlined and numbered), NAME_fragmentNN.png (the
    cut-outs) and NAME.json (bounding boxes, areas, saliency), plus index.html showing
    them all.
    """
    from tqdm import tqdm

    from .. import extract, load_image
    from ..errors import ImageError
    from ..io import list_images
    from ..report import write_extraction, write_index, write_overlay_for_empty

    files = list_images(images)
    out.mkdir(parents=True, exist_ok=True)
    p_used = p if p is not None else _auto_p()
    records = []
    failed = []
    stems: dict[str, int] = {}
    for path in tqdm(files, desc="extracting", unit="img", disable=quiet or len(files) < 2):
        try:
            img = load_image(path)
        except ImageError as exc:
            failed.append(str(exc))
            continue
        stem = path.stem
        if stem in stems:  # same name in two folders
            stems[stem] += 1
            stem = f"{stem}_{stems[stem]}"
        else:
            stems[stem] = 0
        t0 = time.perf_counter()
        ex = extract(img, p_used, config=config)
        ms = (time.perf_counter() - t0) * 1000.0
        rec = write_extraction(out, stem, str(path), ex, ms)
        if not ex.fragments:
            write_overlay_for_empty(out, stem, img)
        records.append(rec)
    index = write_index(out, records)
    n_obj = sum(r.n_fragments for r in records)
    typer.echo(f"{len(records)} image(s), {n_obj} object(s); see {index}")
    for msg in failed:
        typer.secho(f"skipped: {msg}", fg=typer.colors.YELLOW, err=True)
    if failed and not records:
        raise typer.Exit(2)


def _auto_p():
    """None (the learned estimator) when its weights ship, else the thesis's 0.4."""
    try:
        from ..attention import estimator_available
    except ImportError:
        return 0.4
    return None if estimator_available() else 0.4


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("extract")(extract_command)
