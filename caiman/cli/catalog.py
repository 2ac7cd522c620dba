"""`caiman list`, `show` and `schema`: what the catalog holds, an experiment's run table, the spec fields."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from caiman.cli.common import State, console, selected_specs
from caiman.cli.options import MethodOpt, ProfileOpt, SeedOpt, SetOpt, TaskOpt
from caiman.errors import SpecError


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


def show(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    set_: SetOpt = None,
    task: TaskOpt = None,
    method: MethodOpt = None,
    seed: SeedOpt = None,
) -> None:
    """The expanded run table of an experiment: task, method, seed, iterations, num_envs, hash."""
    runs = selected_specs(experiment, profile, set_, task, method, seed)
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


def schema(
    name: Annotated[
        str | None, typer.Argument(help="task, method, train, profile or experiment (default: all five)")
    ] = None,
    markdown: Annotated[bool, typer.Option("--markdown", help="markdown tables (docs/schema.md)")] = False,
) -> None:
    """Every field a task, method, training, profile or experiment YAML may hold: type, default, bounds,
    meaning and unit, generated from the spec models."""
    from caiman import schema as spec_schema

    if name is not None and name not in spec_schema.SCHEMAS:
        raise SpecError("NAME", f"expected one of {', '.join(spec_schema.SCHEMAS)}, got {name!r}")
    if name is None and markdown:
        typer.echo(spec_schema.document(), nl=False)
        return
    names = [name] if name else list(spec_schema.SCHEMAS)
    render = spec_schema.markdown if markdown else spec_schema.text
    typer.echo("\n".join(render(n) for n in names), nl=False)
