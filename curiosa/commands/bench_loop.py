"""``curiosa bench loop``: what the learning loop costs per frame and in RAM."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .objects import BACKGROUNDS, COIL, BackgroundsOption, CoilOption


def bench_loop_command(
    coil: CoilOption = COIL,
    backgrounds: BackgroundsOption = BACKGROUNDS,
    seed: Annotated[int, typer.Option(help="The scenes' seed (as bench objects).")] = 0,
    frames: Annotated[int | None, typer.Option(
        help="Learning frames taken, in order (default: all 2,160).")] = None,
    method: Annotated[list[str] | None, typer.Option(
        help="Keypoint method of a run (repeatable; default: sift and lite).")] = None,
    cascade: Annotated[bool, typer.Option(
        help="Also train the loop's cascades, each cut at --cascade-seconds.")] = False,
    cascade_seconds: Annotated[float, typer.Option(
        help="--cascade: the longest a cascade's training may take (the loop's default "
        "is 90 s).")] = 5.0,
    cascade_workers: Annotated[int, typer.Option(
        help="--cascade: worker processes training the cascades off the loop (as "
        "learn-objects); 0 trains them inside the frames, which then wait.")] = 1,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for loop.md, loop.json, "
                                      "loop.png.")] = Path("bench/results"),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run the learning loop (learn-objects's defaults) over bench objects' learning
    frames and report ms per frame by stage, CPU, RAM, the memory file's size and the
    time to reopen it. Detection quality is bench objects' part."""
    from ..bench.loop import METHODS, run_loop_bench

    res = run_loop_bench(coil, backgrounds, seed=seed, frames=frames,
                         methods=tuple(method) if method else METHODS, cascade=cascade,
                         cascade_seconds=cascade_seconds, cascade_workers=cascade_workers,
                         out=out, progress=not quiet)
    typer.echo(res["summary"])
    typer.echo(f"wrote {out / 'loop.md'}, {out / 'loop.json'}, {out / 'loop.png'}")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    bench_app.command("loop")(bench_loop_command)
