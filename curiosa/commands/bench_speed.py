"""``curiosa bench speed``: curiosa's stages and its peers timed on real images."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def _parse_sizes(text: str) -> tuple[tuple[int, int], ...]:
    from .._validate import parse_size
    from ..errors import ParameterError

    out = []
    for part in text.split(","):
        try:
            w, h = parse_size(part)
        except ParameterError:
            raise ParameterError(f"sizes must look like 320x240,640x480; got {text!r}") from None
        if w < 16 or h < 16:
            raise ParameterError(f"size {part.strip()} is too small (at least 16x16)")
        out.append((w, h))
    return tuple(out)


def speed_command(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for speed.json, speed.md, speed.png.")
    ] = Path("bench/results"),
    images: Annotated[
        int, typer.Option("--images", "-n", min=1, help="Real images (2/3 ECSSD, 1/3 SOD).")
    ] = 15,
    repeats: Annotated[
        int, typer.Option("--repeats", "-r", min=1, help="Timed runs per image, method, size.")
    ] = 20,
    data: Annotated[
        Path | None,
        typer.Option(help="Folder with ECSSD/images and SOD/images. Default: "
                     "$CURIOSA_SALIENCY_DATA or ../shared/data/saliency beside the repo."),
    ] = None,
    sizes: Annotated[
        str, typer.Option(help="Comma-separated WIDTHxHEIGHT sizes to resize to.")
    ] = "320x240,640x480",
    memory: Annotated[
        bool, typer.Option("--memory/--no-memory", help="Measure peak extra memory at 640x480.")
    ] = True,
    only: Annotated[
        list[str] | None,
        typer.Option(help="Time only methods whose name starts with this (repeatable), "
                     "e.g. --only curiosa. --only pipeline."),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Time curiosa (stages and whole, configs default and thesis) and its peers.

    One thread, one warm-up call, then the median of REPEATS runs per image,
    method and size, on real ECSSD and SOD images resized to each size.

    Peers: FT, spectral residual, fine-grained, HC, RC, MB+, Felzenszwalb,
    SLIC, OpenCV mean-shift filtering, and the thesis's peer pipeline
    FT map + mean-shift extraction.

    Timing runs in a child process with OMP/OPENBLAS/MKL/NUMBA threads at 1.
    Run it on an otherwise idle machine (or under nice): the defaults take
    about 15 min on an idle 2-core machine, longer on a busy one.
    """
    from ..bench.speed import run

    report = run(out, n_images=images, repeats=repeats, data_dir=data,
                 sizes=_parse_sizes(sizes), memory=memory, quiet=quiet, only=only)
    res = report["results"]
    if "curiosa.default.whole" in res:
        for cname, s in report["summary"].items():
            parts = [f"{k.removeprefix('whole_').removesuffix('_ms')}: {v:.1f} ms"
                     for k, v in s.items() if k.startswith("whole_")]
            parts += [f"{v:.0f}x faster than FT+mean shift at {k.rsplit('_', 1)[1]}"
                      for k, v in s.items() if k.startswith("speedup_")]
            if s.get("peak_extra_memory_640x480_mb") is not None:
                parts.append(f"peak extra memory {s['peak_extra_memory_640x480_mb']:.1f} MB")
            typer.echo(f"curiosa[{cname}] " + "; ".join(parts))
    typer.echo(f"wrote {Path(out) / 'speed.json'}"
               + (f", {Path(out) / 'speed.md'}, {Path(out) / 'speed.png'}"
                  if "curiosa.default.whole" in res else ""))


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    bench_app.command("speed")(speed_command)
