"""The search-space file of `caiman tune`: its model, loading and validation, and the runs it selects.

The search-space file (YAML)::

    tasks: [single_object]          # optional: restrict the experiment's runs (default: all)
    methods: [caiman]               # optional
    seeds: [0]                      # optional
    pruner: median                  # median | hyperband | threshold | none (default median)
    threshold: 0.0                  # only for pruner: threshold — prune while the value is below it
    pruner_warmup_steps: 300        # optional: no pruning before this many iterations of a trial
    pruner_startup_trials: 2        # optional: complete trials before the median pruner prunes
    sampler_seed: 0                 # optional: seeds the TPE sampler (with the worker and trial count)
    enqueue:                        # optional: points tried first (once per study), e.g. the defaults
      - {method.sigma: 0.5}
    params:
      method.sigma: {type: log_float, low: 0.1, high: 2.0}
      method.alpha1: {type: float, low: 0.0, high: 1.0}
      method.K: {type: int, low: 4, high: 32}
      train.policy.activation: {type: categorical, choices: [elu, relu]}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from caiman.catalog import DuplicateKeyError, parse_yaml
from caiman.errors import SpecError, from_validation_error
from caiman.overrides import SECTIONS, apply
from caiman.spec import RunSpec, reject_bool_numbers


class ParamSpec(BaseModel):
    """One distribution over a dotted spec path."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    _no_bool_numbers = model_validator(mode="before")(reject_bool_numbers)

    type: Literal["float", "log_float", "int", "categorical"]
    low: float | None = None
    high: float | None = None
    step: float | None = Field(default=None, description="float/int only: grid step")
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _check(self) -> ParamSpec:
        if self.type == "categorical":
            if not self.choices:
                raise ValueError("categorical needs a non-empty 'choices' list")
            if self.low is not None or self.high is not None or self.step is not None:
                raise ValueError("categorical takes only 'choices' (no low/high/step)")
            if not all(c is None or isinstance(c, bool | int | float | str) for c in self.choices):
                raise ValueError("categorical choices must be scalars (null, bool, int, float or str)")
            return self
        if self.choices is not None:
            raise ValueError(f"{self.type} takes low/high, not 'choices'")
        if self.low is None or self.high is None:
            raise ValueError(f"{self.type} needs 'low' and 'high'")
        if self.low >= self.high:
            raise ValueError(f"low must be < high (got low={self.low}, high={self.high})")
        if self.type == "log_float":
            if self.low <= 0:
                raise ValueError(f"log_float needs low > 0 (got {self.low})")
            if self.step is not None:
                raise ValueError("log_float takes no 'step'")
        if self.type == "int":
            if self.low != int(self.low) or self.high != int(self.high):
                raise ValueError("int needs integer low and high")
            if self.step is not None and (self.step != int(self.step) or self.step < 1):
                raise ValueError("int step must be a positive integer")
        if self.step is not None and self.step <= 0:
            raise ValueError("step must be > 0")
        return self

    def samples(self) -> list[Any]:
        """Values that must all be valid for the field (used to check the key before any trial)."""
        if self.type == "categorical":
            return list(self.choices or [])
        if self.type == "int":
            return [int(self.low), int(self.high)]  # type: ignore[arg-type]
        return [float(self.low), float(self.high)]  # type: ignore[arg-type]

    def suggest(self, trial: Any, name: str) -> Any:
        if self.type == "categorical":
            return trial.suggest_categorical(name, self.choices)
        if self.type == "int":
            step = int(self.step) if self.step is not None else 1
            return trial.suggest_int(name, int(self.low), int(self.high), step=step)  # type: ignore[arg-type]
        return trial.suggest_float(name, self.low, self.high, log=self.type == "log_float", step=self.step)


class SpaceSpec(BaseModel):
    """The search-space file."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    _no_bool_numbers = model_validator(mode="before")(reject_bool_numbers)

    tasks: list[str] | None = None
    methods: list[str] | None = None
    seeds: list[int] | None = None
    pruner: Literal["median", "hyperband", "threshold", "none"] = "median"
    threshold: float = Field(default=0.0, description="pruner 'threshold': prune while the value is below it")
    pruner_startup_trials: int = Field(
        default=2, ge=0, description="median pruner: complete trials before any pruning"
    )
    pruner_warmup_steps: int = Field(
        default=0, ge=0, description="median/hyperband: steps (iterations) of a trial before it may be pruned"
    )
    sampler_seed: int | None = Field(
        default=None, description="seed of the TPE sampler (worker i uses seed + i); none: unseeded"
    )
    enqueue: list[dict[str, Any]] = Field(
        default_factory=list, description="parameter sets tried first (e.g. the current defaults)"
    )
    params: dict[str, ParamSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _enqueued_known(self) -> SpaceSpec:
        for i, point in enumerate(self.enqueue):
            unknown = sorted(set(point) - set(self.params))
            if unknown:
                raise ValueError(
                    f"enqueue[{i}] names {', '.join(unknown)}, not in params; allowed: {', '.join(self.params)}"
                )
        return self


def load_space(path: Path | str) -> SpaceSpec:
    """Read and validate a space file; every error is a SpecError naming the file and the field."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise SpecError(source, "search-space file not found")
    try:
        data = parse_yaml(path.read_text())
    except UnicodeDecodeError:
        raise SpecError(source, "not a text file (not UTF-8)") from None
    except DuplicateKeyError as exc:
        mark = exc.problem_mark
        raise SpecError(source, f"line {mark.line + 1}, column {mark.column + 1}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise SpecError(source, f"not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise SpecError(
            source, "expected a mapping with 'params' (and optionally tasks, methods, seeds, pruner)"
        )
    try:
        space = SpaceSpec.model_validate(data)
    except ValidationError as err:
        err._caiman_model = SpaceSpec  # type: ignore[attr-defined]
        raise from_validation_error(source, err) from None
    for key in space.params:
        section, _, rest = key.partition(".")
        if section not in SECTIONS or not rest:
            raise SpecError(
                source,
                f"parameter key must start with one of {', '.join(s + '.' for s in SECTIONS)}",
                f"params.{key}",
            )
    return space


def check_space_fields(space: SpaceSpec, run: RunSpec, source: str) -> None:
    """Apply every sample value of every parameter to `run`'s parts: unknown or ill-typed keys fail here."""
    for key, param in space.params.items():
        section, _, rest = key.partition(".")
        model = getattr(run, section)
        for value in param.samples():
            apply(model, {rest: value}, source, f"params.{section}")
    for i, point in enumerate(space.enqueue):
        for key, value in point.items():
            section, _, rest = key.partition(".")
            apply(getattr(run, section), {rest: value}, source, f"enqueue[{i}].{section}")


def _select(runs: list[RunSpec], space: SpaceSpec) -> list[RunSpec]:
    return [
        r
        for r in runs
        if (space.tasks is None or r.task.name in space.tasks)
        and (space.methods is None or r.method.name in space.methods)
        and (space.seeds is None or r.seed in space.seeds)
    ]
