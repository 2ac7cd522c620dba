"""The one error type the CLI turns into a single line and exit code 2."""

from __future__ import annotations

import difflib

from pydantic import ValidationError


class SpecError(Exception):
    """Bad user input: names the source (file or flag), the field path and what is allowed."""

    def __init__(self, source: str, message: str, field: str | None = None):
        self.source = source
        self.field = field
        self.message = message
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")


def _loc_to_path(loc: tuple) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


def close_match(name: str, candidates: list[str]) -> str | None:
    """The candidate `name` is most likely a misspelling of, if any is close enough."""
    found = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1, cutoff=0.75)
    return found[0] if found else None


def _clean_loc(error: dict) -> tuple:
    return tuple(x for x in error["loc"] if not (isinstance(x, str) and x.startswith("function-")))


def from_validation_error(source: str, err: ValidationError, prefix: str = "") -> SpecError:
    """The first pydantic error as a SpecError: field path, message and the offending value.

    An unknown field is reported before any other error (a misspelt required field is also
    'missing': the misspelling is the news), with the closest allowed name when one is close."""
    errors = err.errors()
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    loc = _clean_loc(first)
    path = _loc_to_path(loc)
    if prefix:
        path = f"{prefix}.{path}" if path else prefix
    msg = first["msg"]
    more = len(errors) - 1
    if first["type"] == "bool_not_number":  # a model-level error naming its field (caiman.spec)
        ctx = first.get("ctx") or {}
        field = str(ctx.get("field", ""))
        path = (f"{path}.{field}" if path else field) if field else path
        msg = str(ctx.get("problem", msg))
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
        allowed = _allowed_fields(err, loc)
        if allowed:
            msg += f"; allowed: {', '.join(allowed)}"
        guess = close_match(str(loc[-1]), allowed) if loc and allowed else None
        if guess:
            msg += f"; did you mean {guess!r}?"
            # the field it misspells is then missing too: the same mistake, not one more
            if any(e["type"] == "missing" and _clean_loc(e) == (*loc[:-1], guess) for e in errors):
                more -= 1
    elif "input" in first and first["type"] not in ("missing",) and not isinstance(first["input"], dict):
        msg += f" (got {first['input']!r})"
    if more:
        msg += f" (+{more} more error{'s' if more > 1 else ''})"
    return SpecError(source, msg, path or None)


def _allowed_fields(err: ValidationError, loc: tuple) -> list[str]:
    model = getattr(err, "_caiman_model", None)
    if model is None:
        return []
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part)
        if field is None:
            return []
        model = _model_of(field.annotation)
        if model is None:
            return []
    return sorted(model.model_fields)


def _model_of(annotation):
    from typing import get_args

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation):
        found = _model_of(arg)
        if found is not None:
            return found
    return None
