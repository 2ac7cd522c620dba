"""Spec building blocks: size bounds, strict immutable models, boolean-vs-number checks."""

from __future__ import annotations

import itertools
import math
import types
from typing import Annotated, Any, ClassVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

PositiveFloat = Annotated[float, Field(gt=0)]
PositiveInt = Annotated[int, Field(gt=0)]

# Size bounds: far above any sensible run, low enough that no single field asks for an absurd
# allocation; the run's estimated memory as a whole is checked as well (see `memory_problem`).
MAX_ENVS = 1 << 20  # parallel simulations (training or evaluation)
MAX_STEPS = 100_000  # HL steps per env per PPO iteration
MAX_ITERATIONS = 10_000_000  # PPO iterations
MAX_EPISODES = 10_000_000  # evaluation episodes
MAX_WIDTH = 8192  # units of one hidden layer
MAX_LAYERS = 16  # hidden layers of one MLP
MAX_K = 4096  # CAI samples per state (its memory grows with K^2)
MAX_TRANSITIONS = 100_000_000  # replay buffer capacity / dynamics batch size
MEMORY_SHARE = 0.75  # the most of physical memory (or the cgroup's limit) a run's estimate may take
MEMORY_ENV = "CAIMAN_MAX_MEMORY_GB"  # replaces that limit (GiB; inf: none)
HiddenDims = Annotated[
    list[Annotated[int, Field(gt=0, le=MAX_WIDTH)]],
    Field(max_length=MAX_LAYERS, description=f"hidden layer sizes: at most {MAX_LAYERS} of 1..{MAX_WIDTH}"),
]


def _bare(annotation: Any) -> Any:
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def _union_members(annotation: Any) -> tuple | None:
    return get_args(annotation) if get_origin(annotation) in (Union, types.UnionType) else None


def _wants_number(annotation: Any) -> bool:
    """Whether a field of this type takes an int or a float, and no bool (pydantic would coerce one)."""
    members = [_bare(m) for m in (_union_members(_bare(annotation)) or (annotation,))]
    return any(m in (int, float) for m in members) and not any(m is bool or m is Any for m in members)


def _bool_at(annotation: Any, value: Any, where: str = "") -> str | None:
    """Where in `value` a bool stands for a number of `annotation` ('' for `value` itself), or None."""
    annotation = _bare(annotation)
    if isinstance(value, bool):
        return where if _wants_number(annotation) else None
    members = _union_members(annotation)
    if members is not None:
        return next((w for m in members if (w := _bool_at(m, value, where)) is not None), None)
    origin, args = get_origin(annotation), get_args(annotation)
    if isinstance(value, dict) and origin is dict and len(args) == 2:
        items = [(f"{where}.{k}" if where else str(k), args[1], v) for k, v in value.items()]
    elif isinstance(value, list | tuple) and origin in (list, tuple) and args:
        kinds = args if origin is tuple and args[-1] is not Ellipsis else itertools.repeat(args[0])
        items = [(f"{where}[{i}]", t, v) for i, (t, v) in enumerate(zip(kinds, value, strict=False))]
    else:
        return None
    return next((w for at, t, v in items if (w := _bool_at(t, v, at)) is not None), None)


BOOL_NOT_NUMBER = "Input should be a number, not a boolean (YAML reads true/false/yes/no/on/off as booleans)"


def reject_bool_numbers(cls: type[BaseModel], data: Any) -> Any:
    """Model before-validator: a bool (YAML true/false/yes/no/on/off) where an int or a float is
    expected is an error, where pydantic's lax mode would take it as 1 or 0. Model-level (a field
    before-validator is not allowed on a union's discriminator): the error's ctx names the field
    (`field`, e.g. size[1]), which caiman.errors.from_validation_error appends to the path."""
    if isinstance(data, dict):
        for name, field in cls.model_fields.items():
            if name in data and (where := _bool_at(field.annotation, data[name], name)) is not None:
                raise PydanticCustomError(
                    "bool_not_number", "{field}: {problem}", {"field": where, "problem": BOOL_NOT_NUMBER}
                )
    return data


class Strict(BaseModel):
    """Base: unknown fields are errors, instances are frozen, numbers are not coerced from strings.

    `hash_neutral` maps a field added after runs were made to the value that reproduces the
    behaviour before it existed: at that value the field is left out of the content hash, so
    earlier runs keep their identity; any other value (the new default included) is hashed.
    """

    # allow_inf_nan=False: NaN and +-inf (YAML .nan/.inf, "nan" strings) are errors in every float field
    model_config = ConfigDict(
        extra="forbid", frozen=True, strict=False, validate_default=True, allow_inf_nan=False
    )
    hash_neutral: ClassVar[dict[str, Any]] = {}

    # bools are not numbers in any int or float field (lax mode alone would read true as 1)
    _no_bool_numbers = model_validator(mode="before")(reject_bool_numbers)


def check_range(value: tuple[float, float]) -> tuple[float, float]:
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("bounds must be finite")
    if lo > hi:
        raise ValueError(f"lower bound {lo} exceeds upper bound {hi}")
    return value


Range = Annotated[tuple[float, float], Field(description="[low, high], inclusive")]
