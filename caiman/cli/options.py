"""Option types several commands share (--set, --profile, --task, --method, --seed)."""

from __future__ import annotations

from typing import Annotated

import typer

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="dotted override, e.g. train.num_envs=64 or method.sigma=0.05 (repeatable)"),
]
ProfileOpt = Annotated[
    str | None, typer.Option("--profile", "-p", help="budget profile (default: the experiment's)")
]
TaskOpt = Annotated[list[str] | None, typer.Option("--task", help="only these tasks (repeatable)")]
MethodOpt = Annotated[
    list[str] | None, typer.Option("--method", help="only these methods / variants (repeatable)")
]
SeedOpt = Annotated[list[int] | None, typer.Option("--seed", help="only these seeds (repeatable)")]
