"""The ``curiosa`` command line: a thin typer layer over the public Python API.

Each command lives in a module of :mod:`curiosa.commands` that defines
``register(app, bench_app)``; modules are found automatically, so adding a command
touches no shared file.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import typer

from . import commands
from .errors import CuriosaError

app = typer.Typer(
    name="curiosa",
    help="Curiosity-driven knowledge acquisition: salient objects, unsupervised object "
    "learning and word meanings (after Ramik 2012).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(
    help="Benchmarks: results go to bench/results/ (JSON + markdown).",
    no_args_is_help=True,
)
app.add_typer(bench_app, name="bench")


def _register_all() -> None:
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(app, bench_app)


_register_all()


def _usage_error_types() -> tuple[type[Exception], ...]:
    # typer >= 0.26 carries its own copy of click (``typer._click``), whose
    # ClickException is not click's: catch both, whichever typer is installed.
    types: list[type[Exception]] = []
    try:
        import click
    except ImportError:
        pass
    else:
        types.append(click.ClickException)
    try:
        from typer._click.exceptions import ClickException as TyperClickException
    except ImportError:
        pass
    else:
        types.append(TyperClickException)
    return tuple(types)


_USAGE_ERRORS = _usage_error_types()


def main() -> None:
    """Entry point: run the app, turning curiosa's own errors into one clear line."""
    try:
        # Outside standalone mode click returns (rather than raises) the code of a
        # typer.Exit; pass it on.
        code = app(standalone_mode=False)
        if isinstance(code, int) and code != 0:
            sys.exit(code)
    except CuriosaError as exc:
        typer.secho(f"error: {exc}", fg=typer.colors.RED, err=True)
        sys.exit(2)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.secho("aborted", err=True)
        sys.exit(130)
    except _USAGE_ERRORS as exc:  # unknown command, bad option value, ...
        exc.show()
        sys.exit(exc.exit_code)


if __name__ == "__main__":
    main()
