"""``curiosa learn-words``, ``curiosa describe`` and ``curiosa bench semantics``.

The learned word meanings are kept in the long-term memory (:class:`curiosa.memory.Memory`,
artifacts ``words/colour`` and ``words/temperature``, JSON of the whole
:class:`~curiosa.semantics.WordLearner`) when ``--memory PATH`` is given, and always as
``OUT/words_colour.json`` and ``OUT/words_temperature.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

ARTIFACT = "words/{task}"
DEFAULT_OUT = Path("words")


def _save(learners: dict, out: Path, memory: Path | None) -> list[str]:
    where = []
    for task, wl in learners.items():
        p = wl.save(out / f"words_{task}.json")
        where.append(str(p))
    if memory is not None:
        from ..memory import Memory

        with Memory(memory) as mem:
            with mem.step(info={"command": "learn-words"}):
                for task, wl in learners.items():
                    mem.put_artifact(
                        ARTIFACT.format(task=task),
                        wl.to_bytes(),
                        {"kind": "WordLearner", "task": task, "words": wl.words_,
                         "fitness": wl.fitness_},
                    )
                    for w in wl.words_:
                        mem.add_word(w, {"task": task})
        where.append(f"{memory} (artifacts words/colour, words/temperature)")
    return where


def load_learner(memory: Path | None, learner: Path | None, task: str):
    """The learner saved by ``learn-words``: from ``learner`` (a JSON file), else from the
    memory, else from ``words/words_TASK.json``."""
    from ..errors import DatasetError
    from ..semantics import WordLearner

    if learner is not None:
        return WordLearner.load(learner)
    if memory is not None:
        from ..memory import Memory

        if not Path(memory).is_file():
            raise DatasetError(f"no memory at {memory}: run 'curiosa learn-words --memory'")
        with Memory(memory) as mem:
            data = mem.get_artifact(ARTIFACT.format(task=task))
        if data is None:
            raise DatasetError(
                f"{memory} holds no learned {task} words: run "
                f"'curiosa learn-words --memory {memory}' first"
            )
        return WordLearner.from_bytes(data)
    p = DEFAULT_OUT / f"words_{task}.json"
    if not p.is_file():
        raise DatasetError(
            f"no learned words: give --memory PATH or --learner FILE, or run "
            f"'curiosa learn-words' (writes {p})"
        )
    return WordLearner.load(p)


def learn_words_command(
    memory: Annotated[
        Path | None, typer.Option("--memory", "-m", help="Long-term memory file (SQLite).")
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for results.")] = DEFAULT_OUT,
    runs: Annotated[int, typer.Option(min=1, help="Runs of the learning curve.")] = 10,
    quick: Annotated[bool, typer.Option(help="Fewer runs and folds (a smoke test).")] = False,
    coil: Annotated[
        Path | None, typer.Option(help="COIL-100 folder (default: ../shared/data/coil100).")
    ] = None,
) -> None:
    """Learn colour words (and warm / cool / neutral) from the tagged COIL-100 objects.

    Cross-validated accuracy, learning curve (Fig. 38), WCS chart (Fig. 36), fit time and
    baselines go to OUT (semantics.md, semantics.json, PNGs); the learners fitted on all
    tagged objects go to OUT/words_*.json and, with --memory, into the memory.
    """
    from ..semantics.bench import run

    if memory is not None:
        from ..memory import Memory

        # Check the memory before minutes of learning: a foreign or corrupt file is
        # refused now (and left untouched), not after the work is done.
        with Memory(memory):
            pass
    res, final = run(out, runs=runs, quick=quick, coil_dir=coil, log=typer.echo)
    for where in _save(final, out, memory):
        typer.echo(f"saved: {where}")
    typer.echo(f"report: {out / 'semantics.md'}")


def describe_command(
    images: Annotated[list[Path], typer.Argument(help="Images of one object each.")],
    memory: Annotated[
        Path | None, typer.Option("--memory", "-m", help="Memory written by learn-words.")
    ] = None,
    learner: Annotated[
        Path | None, typer.Option(help="A learner JSON file instead of the memory.")
    ] = None,
    task: Annotated[str, typer.Option(help="'colour' or 'temperature'.")] = "colour",
    as_json: Annotated[bool, typer.Option("--json", help="JSON lines with confidences.")] = False,
) -> None:
    """Name the colours of the object in each image: one line per image, the path, a tab,
    the words separated by spaces (with --json: one JSON object per line, words with
    their confidences).

    The image's segments (black background dropped, see curiosa.semantics.coil) are the
    features."""
    from .. import load_image
    from ..errors import ImageError, ParameterError
    from ..semantics.coil import image_features

    if task not in ("colour", "temperature"):
        raise ParameterError(f"--task must be 'colour' or 'temperature', got {task!r}")
    wl = load_learner(memory, learner, task)
    failed = 0
    for path in images:
        try:
            x, w = image_features(load_image(path))
        except ImageError as exc:
            typer.secho(f"skipped: {exc}", fg=typer.colors.YELLOW, err=True)
            failed += 1
            continue
        words = wl.describe(x, w) if len(x) else []
        if as_json:
            typer.echo(json.dumps({"path": str(path), "words": {k: v for k, v in words}}))
        else:
            typer.echo(f"{path}\t{' '.join(k for k, _ in words)}")
    if failed and failed == len(images):
        # a CuriosaError (not typer.Exit, whose code main() drops with standalone_mode
        # off) so that the command exits with status 2
        raise ImageError(f"none of the {failed} image(s) could be read")


def bench_semantics_command(
    out: Annotated[Path, typer.Option("--out", "-o", help="Results folder.")] = Path(
        "bench/results"
    ),
    runs: Annotated[int, typer.Option(min=1, help="Runs of the learning curve.")] = 10,
    quick: Annotated[bool, typer.Option(help="Fewer runs and folds.")] = False,
    sensors: Annotated[
        bool, typer.Option("--sensors/--no-sensors", help="Also the multi-sensor study.")
    ] = True,
) -> None:
    """Colour naming on COIL-100 against baselines: writes OUT/semantics.md (+ JSON, PNGs)."""
    from ..semantics.bench import run

    res, _ = run(out, runs=runs, quick=quick, log=typer.echo)
    if sensors:
        try:
            from ..semantics.sensors import bench_sensors
        except ImportError:
            pass
        else:
            bench_sensors(out, quick=quick, log=typer.echo)
    typer.echo(f"wrote {out / 'semantics.md'}")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("learn-words")(learn_words_command)
    app.command("describe")(describe_command)
    bench_app.command("semantics")(bench_semantics_command)
