"""`caiman tune`: an Optuna study over spec fields."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from caiman.cli.common import State
from caiman.cli.options import ProfileOpt, SetOpt
from caiman.errors import SpecError
from caiman.overrides import parse_set_args


def tune(
    experiment: Annotated[str, typer.Argument(help="experiment whose runs the trials train")],
    space: Annotated[
        Path, typer.Option("--space", help="search-space YAML (dotted spec paths -> distributions)")
    ],
    trials: Annotated[int, typer.Option("--trials", help="trials in total (a rerun continues toward it)")],
    workers: Annotated[int, typer.Option("--workers", "-w", help="parallel worker processes")] = 1,
    study: Annotated[
        str | None, typer.Option("--study", help="study name (default EXPERIMENT-PROFILE-tune)")
    ] = None,
    storage: Annotated[
        str | None,
        typer.Option("--storage", help="Optuna RDB URL or journal file (default .caiman/tune/STUDY.journal)"),
    ] = None,
    profile: ProfileOpt = None,
    set_: SetOpt = None,
) -> None:
    """Optuna search over spec fields; objective: mean AUC of eval success; best params as a YAML overlay."""
    from caiman.track.store import check_reachable
    from caiman.tune import tune as run_tune

    if not space.is_file():
        raise SpecError("--space", f"no such file: {space}")
    check_reachable()
    run_tune(
        experiment,
        space,
        trials,
        workers=workers,
        study=study,
        storage=storage,
        profile=profile,
        cli_sets=parse_set_args(set_ or []),
        catalog=State.catalog(),
        echo=typer.echo,
    )
