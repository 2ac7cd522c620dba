"""What every command module shares: the console, the state the root callback sets (--catalog),
and small parsing and formatting helpers."""

from __future__ import annotations

import sys
from pathlib import Path

from rich.console import Console

from caiman.catalog import Catalog
from caiman.errors import SpecError

console = Console(width=None if sys.stdout.isatty() else 160)


class State:
    catalog_dirs: list[Path] = []

    @classmethod
    def catalog(cls) -> Catalog:
        return Catalog.from_env(cls.catalog_dirs)


def _fmt_s(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


def _int_list(text: str, flag: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise SpecError(flag, f"expected comma-separated positive integers, got {text!r}") from None
    if not values or min(values) <= 0:
        raise SpecError(flag, f"expected comma-separated positive integers, got {text!r}")
    return values


def selected_specs(experiment, profile, set_, task, method, seed) -> list:
    """The RunSpecs of `experiment` under `profile` and the --set overrides, narrowed by --task/--method/--seed."""
    from caiman.orchestrate.expand import expand, select
    from caiman.overrides import parse_set_args

    return select(
        expand(State.catalog(), experiment, profile, parse_set_args(set_ or [])), task, method, seed
    )
