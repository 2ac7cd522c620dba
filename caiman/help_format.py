"""`--help` output: a flag (`--all`, `--gifs/--no-gifs`, `--help`) shows no `<bool>` value column,
since it takes no value; options with a value keep typer's `<int>`, `<path>`, ... types.

Importing this module applies it (caiman.cli does) to typer's option class, for every command."""

from __future__ import annotations

import typer.core

_display_type_rich = typer.core.TyperOption.display_type_rich


def _flag_shows_no_type(self: typer.core.TyperOption, ctx) -> str | None:
    """None (no type column) for a flag, typer's own rendering for everything else."""
    if self.is_flag and not self.count:
        return None
    return _display_type_rich(self, ctx)


typer.core.TyperOption.display_type_rich = _flag_shows_no_type
