"""The spec schema as tables (`caiman schema task|method|train|profile|experiment`), generated from the
pydantic models so that the documentation cannot drift from what the loader accepts."""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from annotated_types import Ge, Gt, Le, Lt, MaxLen
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from caiman.spec import ExperimentSpec, MethodSpec, ProfileSpec, TaskSpec, TrainSpec

SCHEMAS: dict[str, type[BaseModel]] = {
    "task": TaskSpec,
    "method": MethodSpec,
    "train": TrainSpec,
    "profile": ProfileSpec,
    "experiment": ExperimentSpec,
}


@dataclass(frozen=True)
class FieldDoc:
    """One row of a schema table: a dotted path and what the loader accepts there."""

    path: str
    type: str
    default: str
    allowed: str
    description: str


def _strip(annotation: Any) -> tuple[Any, list[Any]]:
    """The bare type under Annotated[...] layers, with their metadata."""
    meta: list[Any] = []
    while get_origin(annotation) is Annotated:
        args = get_args(annotation)
        annotation, meta = args[0], meta + list(args[1:])
    return annotation, meta


def _members(annotation: Any) -> tuple[Any, ...]:
    return get_args(annotation) if get_origin(annotation) in (Union, types.UnionType) else (annotation,)


def _is_model(t: Any) -> bool:
    return isinstance(t, type) and issubclass(t, BaseModel)


def type_name(annotation: Any) -> str:
    """A short reader's name: float, int, [float, float], list[int], box | cart, TaskSpec, null."""
    t, _ = _strip(annotation)
    members = _members(t)
    if len(members) > 1:
        return " | ".join(type_name(m) for m in members)
    if t is type(None):
        return "null"
    if get_origin(t) is Literal:
        return " | ".join(str(a) for a in get_args(t))
    origin, args = get_origin(t), get_args(t)
    if origin is tuple:
        return "[" + ", ".join(type_name(a) for a in args if a is not Ellipsis) + "]"
    if origin is list:
        return f"list[{type_name(args[0])}]"
    if origin is dict:
        return f"map[{type_name(args[0])}, {type_name(args[1])}]"
    if _is_model(t):
        return t.__name__
    return getattr(t, "__name__", str(t))


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _bounds(meta: list[Any]) -> list[str]:
    out = []
    for m in meta:
        items = m.metadata if isinstance(m, FieldInfo) else [m]
        for item in items:
            if isinstance(item, Gt):
                out.append(f"> {_num(item.gt)}")
            elif isinstance(item, Ge):
                out.append(f">= {_num(item.ge)}")
            elif isinstance(item, Lt):
                out.append(f"< {_num(item.lt)}")
            elif isinstance(item, Le):
                out.append(f"<= {_num(item.le)}")
            elif isinstance(item, MaxLen):
                out.append(f"at most {item.max_length} items")
    return out


def _lower_first(bounds: list[str]) -> list[str]:
    return sorted(bounds, key=lambda b: 0 if b.startswith(">") else 1)


def allowed(info: FieldInfo) -> str:
    """The bounds pydantic enforces on a field, then on its items (a Literal's choices are its type)."""
    t, meta = _strip(info.annotation)
    own = _bounds([info]) + _bounds(meta)
    sizes = [b for b in own if b.startswith("at most")]
    parts = _lower_first([b for b in own if not b.startswith("at most")]) + sizes
    if get_origin(t) in (list, tuple):
        inner = [b for a in get_args(t) if a is not Ellipsis for b in _bounds(_strip(a)[1])]
        parts += [f"each {b}" for b in _lower_first(list(dict.fromkeys(inner)))]
    return "; ".join(dict.fromkeys(parts))


def default_text(info: FieldInfo) -> str:
    if info.is_required():
        return "required"
    value = info.default if info.default is not PydanticUndefined else info.default_factory()
    if isinstance(value, BaseModel):
        return "(see below)"
    if value is None:
        return "null"
    if isinstance(value, tuple):
        value = list(value)
    return str(value).replace("'", "")


def rows(model: type[BaseModel], prefix: str = "") -> list[FieldDoc]:
    """Every field of `model`, nested models expanded below their parent (`object.size`); a union
    of models (e.g. target: fixed | area) lists each member under `field[kind=...]`."""
    out: list[FieldDoc] = []
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        t, _ = _strip(info.annotation)
        nested = [m for m in _members(t) if _is_model(m)]
        items = get_args(t)[0] if get_origin(t) is list and get_args(t) else None
        if _is_model(items):  # a list of models (an experiment's groups): its items' fields as `groups[].x`
            nested, path_items = [items], f"{path}[]."
        else:
            path_items = f"{path}."
        desc = (info.description or "").replace("\n", " ")
        if not desc and len(nested) == 1:
            desc = _doc_line(nested[0])
        out.append(FieldDoc(path, type_name(info.annotation), default_text(info), allowed(info), desc))
        for sub in nested:
            if len(nested) > 1:
                kind = sub.model_fields.get("kind")
                label = kind.default if kind is not None else sub.__name__
                out.append(FieldDoc(f"{path}[kind={label}]", sub.__name__, "", "", _doc_line(sub)))
                out += rows(sub, f"{path}[kind={label}].")
            else:
                out += rows(sub, path_items)
    return out


def _doc_line(model: type[BaseModel]) -> str:
    """The docstring's first paragraph on one line."""
    return " ".join(line.strip() for line in (model.__doc__ or "").strip().split("\n\n")[0].splitlines())


def markdown(name: str) -> str:
    """The schema of `name` as a markdown table, headed by the model's docstring."""
    model = SCHEMAS[name]
    lines = [
        f"### `{name}` ({model.__name__})",
        "",
        _doc_line(model),
        "",
        "| field | type | default | allowed | meaning (unit) |",
        "|---|---|---|---|---|",
    ]
    for r in rows(model):
        cells = [f"`{r.path}`", r.type, r.default, r.allowed, r.description]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def text(name: str) -> str:
    """The schema of `name` for a terminal: one field per line, its facts indented below."""
    model = SCHEMAS[name]
    lines = [f"{name} ({model.__name__}): {_doc_line(model)}", ""]
    for r in rows(model):
        default = f"default {r.default}" if r.default not in ("", "required") else r.default
        facts = ", ".join(p for p in (r.type, default, r.allowed) if p)
        lines.append(f"{r.path}  [{facts}]")
        if r.description:
            lines.append(f"    {r.description}")
    return "\n".join(lines) + "\n"


SCHEMA_DOC_HEADER = """# The spec schema

Generated by `caiman schema --markdown` from the pydantic models in `caiman/spec/`; a test fails
when this file and the models disagree (regenerate: `caiman schema --markdown > docs/schema.md`).
Every model forbids unknown fields; numbers are finite and never booleans; `[a, b]` ranges are
inclusive with a <= b. Units are in parentheses, (-) for none. A dotted `--set` override uses these
paths (`--set task.object.mass=6`, `--set train.ppo.schedule=fixed`); a union member is chosen by its
`kind`.
"""


def document() -> str:
    """docs/schema.md: the header and every schema's table."""
    return SCHEMA_DOC_HEADER + "".join("\n" + markdown(name) for name in SCHEMAS)
