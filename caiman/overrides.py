"""Dotted-path overrides (`--set train.num_envs=64`), validated exactly like YAML."""

from __future__ import annotations

import copy
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from caiman.catalog import DuplicateKeyError, parse_yaml
from caiman.errors import SpecError, close_match, from_validation_error

SECTIONS = ("task", "method", "train")


def parse_set_args(items: list[str], source: str = "--set") -> dict[str, Any]:
    """`key=value` strings to a dict; values parsed as YAML scalars or flow collections (safely)."""
    out: dict[str, Any] = {}
    for item in items:
        flag = f"{source} {item}"
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SpecError(flag, "expected key=value with a dotted key, e.g. train.num_envs=64")
        try:
            value = parse_yaml(raw) if raw.strip() else ""
        except DuplicateKeyError as exc:
            raise SpecError(flag, f"duplicate key {exc.key!r} in the value", key) from None
        except yaml.YAMLError as exc:
            raise SpecError(flag, f"value is not valid YAML: {str(exc).splitlines()[0]}", key) from None
        for other in out:
            if other == key or other.startswith(key + ".") or key.startswith(other + "."):
                raise SpecError(flag, f"conflicts with the earlier override of {other!r}", key)
        out[key] = value
    return out


def split_by_section(overrides: dict[str, Any], source: str) -> dict[str, dict[str, Any]]:
    """{'train.num_envs': 64} -> {'train': {'num_envs': 64}}; the section must be task, method or train."""
    out: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    for key, value in overrides.items():
        section, _, rest = key.partition(".")
        if section not in SECTIONS or not rest:
            raise SpecError(
                source, f"override key must start with one of {', '.join(s + '.' for s in SECTIONS)}", key
            )
        out[section][rest] = value
    return out


def apply(model: BaseModel, overrides: dict[str, Any], source: str, prefix: str) -> BaseModel:
    """A copy of `model` with dotted `overrides` set, re-validated; errors name `source` and the path."""
    if not overrides:
        return model
    data = copy.deepcopy(model.model_dump())
    for path, value in overrides.items():
        _set_path(data, path.split("."), value, source, f"{prefix}.{path}")
    try:
        return type(model).model_validate(data)
    except ValidationError as err:
        err._caiman_model = type(model)  # type: ignore[attr-defined]
        raise from_validation_error(source, err, prefix) from None


def _set_path(data: dict, parts: list[str], value: Any, source: str, full: str) -> None:
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if not isinstance(node, dict):
            raise SpecError(source, "cannot set a field inside a non-mapping value", full)
        if part not in node:
            allowed = ", ".join(sorted(node)) if node else "none"
            guess = close_match(part, list(node))
            hint = f"; did you mean {guess!r}?" if guess else ""
            raise SpecError(source, f"unknown field {part!r}; allowed: {allowed}{hint}", full)
        if last:
            node[part] = value
        else:
            if node[part] is None:
                node[part] = {}
            node = node[part]
