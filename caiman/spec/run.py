"""RunSpec: one fully resolved (task, method, train, seed, profile), hashed by content."""

from __future__ import annotations

import hashlib
import json
from typing import Any

from pydantic import BaseModel, Field, TypeAdapter, model_validator

from caiman.errors import SpecError
from caiman.spec.base import Strict
from caiman.spec.memory import memory_estimate, memory_problem
from caiman.spec.method import MethodSpec
from caiman.spec.task import TaskSpec
from caiman.spec.train import TrainSpec, backend_conflict

# --------------------------------------------------------------------------- run


RUN_ALIAS_PREFIX = "run:"


def run_alias(spec_hash: str) -> str:
    """The residual alias naming the version registered by the run with spec hash `spec_hash`."""
    return f"{RUN_ALIAS_PREFIX}{spec_hash}"


def aliased_run(alias: str) -> str | None:
    """The spec hash a `run:<hash>` alias names; None for `latest` and `seed<k>`."""
    return alias[len(RUN_ALIAS_PREFIX) :] if alias.startswith(RUN_ALIAS_PREFIX) else None


class RunSpec(Strict):
    """One fully resolved run. Its hash is the identity used for dedup and resume."""

    experiment: str = Field(description="the experiment it belongs to (not part of the hash)")
    profile: str
    variant: str = Field(description="label: the method name, or the group's variant")
    seed: int
    task: TaskSpec
    method: MethodSpec
    train: TrainSpec
    residual_from: str | None = Field(default=None, description="source task of a pretrained residual")
    residual_alias: str = Field(
        default="latest",
        description="registered version to start from: latest, seed<k>, or run:<hash> (the version "
        "that run registered)",
    )

    @model_validator(mode="after")
    def _consistent(self) -> RunSpec:
        if self.method.w1 is None:
            raise ValueError("method.w1 must be resolved (RunSpec.resolve fills it from the task)")
        if self.residual_from is not None and self.method.dynamics != "residual":
            raise ValueError("residual_from needs a method with dynamics 'residual'")
        return self

    @model_validator(mode="after")
    def _backend_fits(self) -> RunSpec:
        """The physics backend and device against the task (a SpecError naming the field: the rule
        spans train and task, so it is checked once every layer is applied)."""
        source = f"{self.experiment}: {self.task.name} x {self.method.name}"
        conflict = backend_conflict(self.train.backend, self.train.device)
        if conflict is not None:
            raise SpecError(source, conflict, "train.device")
        return self

    @model_validator(mode="after")
    def _fits_in_memory(self) -> RunSpec:
        """The whole run's estimate (the task's robot and walls, the method's CAI and replay buffer):
        a SpecError naming the run, since no single field or file is at fault."""
        problem = memory_problem(memory_estimate(self.train, self.task, self.method))
        if problem:
            raise SpecError(f"{self.experiment}: {self.task.name} x {self.method.name}", problem)
        return self

    @property
    def hash(self) -> str:
        """Stable content hash (12 hex digits) of everything that changes the run's result."""
        return spec_hash(hashed_dump(self, exclude={"experiment"}))

    @property
    def run_name(self) -> str:
        return f"{self.task.name}/{self.variant}/s{self.seed}"


def hashed_dump(model: BaseModel, exclude: set[str] | None = None) -> dict[str, Any]:
    """model_dump(mode="json") without the fields that sit at their hash-neutral (legacy) value, and
    with a method's unread fields at their defaults (MethodSpec.bonus_only)."""
    data = model.model_dump(mode="json", exclude=exclude)
    _drop_neutral(model, data)
    return data


def _default_dump(model: BaseModel, name: str) -> Any:
    """A field's default value as model_dump(mode="json") writes it."""
    info = type(model).model_fields[name]
    value = info.get_default(call_default_factory=True)
    return TypeAdapter(info.annotation).dump_python(value, mode="json")


def _drop_neutral(model: Any, data: Any) -> None:
    if isinstance(model, BaseModel) and isinstance(data, dict):
        if isinstance(model, MethodSpec):
            for name in model.unread_fields():
                if name in data:
                    data[name] = _default_dump(model, name)
        neutral = getattr(type(model), "hash_neutral", {})
        for name in list(data):
            value = getattr(model, name, None)
            if name in neutral and data[name] == neutral[name]:
                del data[name]
            else:
                _drop_neutral(value, data[name])
    elif isinstance(model, (list, tuple)) and isinstance(data, list):
        for item, dumped in zip(model, data, strict=False):
            _drop_neutral(item, dumped)


def spec_hash(data: Any) -> str:
    """sha256 of canonical JSON (sorted keys, no whitespace, floats in repr), first 12 hex digits."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:12]
