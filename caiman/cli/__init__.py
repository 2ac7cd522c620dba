"""The `caiman` command line: parse, call, print. Bad input is one line on stderr and exit code 2.

The app, its root options and the entry point live here; the commands live in one module per group
(catalog, runs, results, tune, bench, lowlevel), each importing what it runs inside the command."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Annotated

import typer

from caiman import __version__, help_format  # noqa: F401 (importing it shows flags without <bool>)
from caiman.cli import bench, catalog, lowlevel, results, runs, tune
from caiman.cli.common import State
from caiman.errors import SpecError
from caiman.track.interrupts import interrupt

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    invoke_without_command=True,  # `caiman --version` alone reaches root(); anything else needs a command
    pretty_exceptions_enable=False,
    help="Causal action influence for whole-body object pushing, on MuJoCo.",
)


def root(
    ctx: typer.Context,
    version: Annotated[bool, typer.Option("--version", help="print the version and exit")] = False,
    catalog: Annotated[
        list[Path] | None,
        typer.Option(
            "--catalog",
            "--registry",
            help="a folder of your own tasks/, methods/, profiles/, experiments/ (repeatable; "
            "--registry is its old name)",
        ),
    ] = None,
) -> None:
    """caiman: sweeps of CAIMAN and its baselines, tracked in MLflow."""
    # not an eager callback: click checks the command name first, so `--version true` is an error
    if version:
        typer.echo(f"caiman {__version__}")
        raise typer.Exit()
    if ctx.invoked_subcommand is None:
        ctx.fail("Missing command.")
    State.catalog_dirs = list(catalog or [])


# `caiman --help` lists the commands in this order (then the groups: bench, probe, lowlevel)
app.callback()(root)
app.command("list")(catalog.list_cmd)
app.command()(catalog.show)
app.command()(runs.run)
app.command()(runs.sweep)
app.command()(runs.status)
app.command()(runs.transfer)
app.command("restore-residuals")(runs.restore_residuals)
app.command()(results.ui)
app.command()(results.report)
app.command()(tune.tune)
app.command()(results.render)
app.command()(results.play)
app.command()(results.plot)
app.command()(catalog.schema)
app.add_typer(bench.bench_app, name="bench")
app.add_typer(bench.probe_app, name="probe")
app.add_typer(lowlevel.lowlevel_app, name="lowlevel")


def main() -> None:
    """Entry point: one line and exit 2 for bad input, never a traceback for it."""
    signal.signal(signal.SIGINT, interrupt)  # Ctrl-C waits for a store call in progress
    try:
        rv = app(standalone_mode=False)
    except SpecError as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except typer.TyperException as err:  # usage errors: unknown option, missing argument, bad value
        message = err.format_message() if hasattr(err, "format_message") else str(err)
        typer.echo(f"error: {message}", err=True)
        sys.exit(2)
    sys.exit(rv if isinstance(rv, int) else 0)
