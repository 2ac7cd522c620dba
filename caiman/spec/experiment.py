"""ExperimentSpec: groups of tasks x methods x seeds, and profiles over them."""

from __future__ import annotations

from typing import Any

from pydantic import Field, field_validator, model_validator

from caiman.spec.base import PositiveInt, Strict

# --------------------------------------------------------------------------- experiment


class ProfileSpec(Strict):
    """A named budget applied on top of an experiment (paper, smoke, ...), and the design choices it
    adopts beneath the experiment's own."""

    description: str = Field(default="", description="one line for `caiman list`")
    extends: str | None = Field(
        default=None,
        description="a registry profile this one starts from: its seeds, iterations, defaults, "
        "task_defaults and set apply first, this profile's own entries over them",
    )
    seeds: list[int] | None = Field(
        default=None, description="replaces the experiment's seeds and its groups' own"
    )
    iterations: int | dict[str, PositiveInt] | None = Field(
        default=None, description="iterations for every task, or per task name (-)"
    )
    defaults: dict[str, Any] = Field(
        default_factory=dict,
        description="dotted overrides applied before the experiment's and its groups' `set`: design "
        "choices the profile adopts, which an experiment or a diagnosis arm that sets the field keeps",
    )
    task_defaults: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="per task name, dotted overrides applied to that task's runs right after `defaults` "
        "(beneath the experiment's `set`): design choices the profile adopts for some tasks only",
    )
    set: dict[str, Any] = Field(
        default_factory=dict,
        description="dotted overrides applied after the experiment's and its groups' `set` (the budget: "
        "task.*, method.*, train.*); --set still wins",
    )

    @field_validator("iterations")
    @classmethod
    def _positive(cls, value: int | dict | None) -> int | dict | None:
        if isinstance(value, int) and value <= 0:
            raise ValueError("must be > 0")
        return value


def _distinct_seeds(seeds: list[int] | None) -> list[int] | None:
    if seeds is not None and len(set(seeds)) != len(seeds):
        raise ValueError("seeds must be distinct")
    return seeds


class GroupSpec(Strict):
    """Tasks x methods run with the experiment's seeds (or the group's own)."""

    tasks: list[str] = Field(min_length=1, description="task names of the catalog")
    methods: list[str] = Field(min_length=1, description="method names of the catalog")
    seeds: list[int] | None = Field(
        default=None,
        min_length=1,
        description="the seeds this group runs instead of the experiment's, distinct (a profile's "
        "seeds replace both); a run another group already holds is listed once, two specs under one "
        "run name (task, variant, seed) are an error",
    )
    variant: str | None = Field(default=None, description="label of the runs (default: the method name)")
    residual_from: str | None = Field(
        default=None, description="initialise the residual from the registered model of this task"
    )
    residual_run_in: str | None = Field(
        default=None,
        description="pin the residual to the version registered by this experiment's run of "
        "residual_from with the same method, seed and profile (default: the newest version)",
    )
    set: dict[str, Any] = Field(default_factory=dict, description="dotted overrides for this group")

    @field_validator("seeds")
    @classmethod
    def _distinct(cls, seeds: list[int] | None) -> list[int] | None:
        return _distinct_seeds(seeds)

    @model_validator(mode="after")
    def _pin_needs_source(self) -> GroupSpec:
        if self.residual_run_in is not None and self.residual_from is None:
            raise ValueError("residual_run_in needs residual_from")
        return self


class ExperimentSpec(Strict):
    """A sweep: groups of (task, method) x seeds, per-task iteration counts, profiles."""

    name: str = Field(description="experiment name (the YAML file's stem)")
    description: str = Field(default="", description="one line for listings and the MLflow experiment")
    seeds: list[int] = Field(
        min_length=1, description="the seeds every group runs unless it names its own, distinct"
    )
    groups: list[GroupSpec] = Field(min_length=1, description="tasks x methods, with their overrides")
    iterations: dict[str, PositiveInt] = Field(
        default_factory=dict, description="PPO iterations per task (-)"
    )
    set: dict[str, Any] = Field(default_factory=dict, description="dotted overrides for every run")
    profiles: dict[str, ProfileSpec] = Field(
        default_factory=dict, description="per-experiment additions to the registry's profiles"
    )
    default_profile: str = Field(default="paper", description="the profile used when none is given")

    @field_validator("seeds")
    @classmethod
    def _distinct(cls, seeds: list[int] | None) -> list[int] | None:
        return _distinct_seeds(seeds)
