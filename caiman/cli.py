"""The `caiman` command line: parse, call, print. Bad input is one line on stderr and exit code 2."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from caiman import __version__
from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import expand
from caiman.overrides import parse_set_args

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Causal action influence for whole-body object pushing, on MuJoCo.",
)
console = Console(width=None if sys.stdout.isatty() else 160)

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="dotted override, e.g. train.num_envs=64 or method.sigma=0.05 (repeatable)"),
]
ProfileOpt = Annotated[
    str | None, typer.Option("--profile", "-p", help="budget profile (default: the experiment's)")
]


class State:
    registry: list[Path] = []

    @classmethod
    def catalog(cls) -> Catalog:
        return Catalog.from_env(cls.registry)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"caiman {__version__}")
        raise typer.Exit()


@app.callback()
def root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="print the version and exit")
    ] = False,
    registry: Annotated[
        list[Path] | None,
        typer.Option(
            "--registry", help="a folder of your own tasks/, methods/, profiles/, experiments/ (repeatable)"
        ),
    ] = None,
) -> None:
    """caiman: sweeps of CAIMAN and its baselines, tracked in MLflow."""
    State.registry = list(registry or [])


@app.command("list")
def list_cmd() -> None:
    """Tasks, methods, profiles and experiments in the catalog, one line each."""
    cat = State.catalog()
    for kind, label in (
        ("tasks", "task"),
        ("methods", "method"),
        ("profiles", "profile"),
        ("experiments", "experiment"),
    ):
        for name in cat.names(kind):
            spec = cat.load(kind, name)
            typer.echo(f"{label:<11}{name:<28}{getattr(spec, 'description', '')}")


@app.command()
def show(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    set_: SetOpt = None,
) -> None:
    """The expanded run table of an experiment: task, method, seed, iterations, num_envs, hash."""
    runs = expand(State.catalog(), experiment, profile, parse_set_args(set_ or []))
    table = Table(title=f"{runs[0].experiment} (profile {runs[0].profile}): {len(runs)} runs")
    for col in ("#", "task", "method", "seed", "iterations", "num_envs", "hash"):
        table.add_column(col, justify="right" if col in ("#", "seed", "iterations", "num_envs") else "left")
    for i, run in enumerate(runs):
        table.add_row(
            str(i),
            run.task.name,
            run.variant,
            str(run.seed),
            str(run.train.iterations),
            str(run.train.num_envs),
            run.hash,
        )
    console.print(table)


def main() -> None:
    """Entry point: one line and exit 2 for bad input, never a traceback for it."""
    try:
        rv = app(standalone_mode=False)
    except SpecError as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(130)
    except typer.TyperException as err:  # usage errors: unknown option, missing argument, bad value
        message = err.format_message() if hasattr(err, "format_message") else str(err)
        typer.echo(f"error: {message}", err=True)
        sys.exit(2)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
