"""Experiment + profile + overrides -> the list of fully resolved RunSpecs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from caiman.catalog import Catalog
from caiman.errors import SpecError, from_validation_error
from caiman.overrides import apply, split_by_section
from caiman.spec import ExperimentSpec, GroupSpec, ProfileSpec, RunSpec, TrainSpec, run_alias

DEFAULT_PROFILE = "paper"


@dataclass(frozen=True)
class Layer:
    """One set of dotted overrides and where it came from (for error messages)."""

    source: str
    sets: dict[str, Any]


def resolve_run(
    catalog: Catalog,
    *,
    experiment: str,
    profile: str,
    task: str,
    method: str,
    seed: int,
    layers: list[Layer],
    iterations: int | None = None,
    variant: str | None = None,
    residual_from: str | None = None,
    residual_alias: str = "latest",
) -> RunSpec:
    """Load task and method, fill the task's w1, apply the layers in order, and validate the run."""
    task_spec = catalog.task(task)
    method_spec = catalog.method(method)
    if method_spec.w1 is None:
        method_spec = method_spec.model_copy(update={"w1": task_spec.w1})
    train = TrainSpec() if iterations is None else TrainSpec(iterations=iterations)
    for layer in layers:
        parts = split_by_section(layer.sets, layer.source)
        task_spec = apply(task_spec, parts["task"], layer.source, "task")
        method_spec = apply(method_spec, parts["method"], layer.source, "method")
        train = apply(train, parts["train"], layer.source, "train")
    try:
        return RunSpec(
            experiment=experiment,
            profile=profile,
            variant=variant or method,
            seed=seed,
            task=task_spec,
            method=method_spec,
            train=train,
            residual_from=residual_from,
            residual_alias=residual_alias,
        )
    except ValidationError as err:
        err._caiman_model = RunSpec  # type: ignore[attr-defined]
        raise from_validation_error(f"{experiment}: {task} x {method}", err) from None
    except ValueError as err:
        raise SpecError(f"{experiment}: {task} x {method}", str(err).strip().splitlines()[0]) from None


@dataclass(frozen=True)
class ResolvedProfile:
    """A profile's layers (each the registry's entry, then the experiment's own entry of the same
    name) and its merged seeds, iterations and description. A run applies `defaults`, then its
    task's `task_defaults`, then the experiment's and its group's `set`, then `budget`, then --set."""

    defaults: list[Layer]
    budget: list[Layer]
    spec: ProfileSpec
    task_defaults: tuple[tuple[str, dict[str, dict[str, Any]]], ...] = ()  # (source, task -> overrides)

    def around(self, *inner: Layer, task: str | None = None) -> list[Layer]:
        """The layers of a run of `task` whose own layers are `inner`, in order."""
        per_task = [
            Layer(f"{where}: task_defaults.{task}", sets[task])
            for where, sets in self.task_defaults
            if task in sets
        ]
        return [*self.defaults, *per_task, *inner, *self.budget]


def _task_defaults(catalog: Catalog, spec: ProfileSpec, where: str) -> tuple[str, dict[str, dict[str, Any]]]:
    """A profile's task_defaults with its source, every task name checked against the catalog."""
    tasks = set(catalog.names("tasks"))
    for name in spec.task_defaults:
        if name not in tasks:
            raise SpecError(
                where, f"unknown task {name!r}; known: {', '.join(sorted(tasks))}", "task_defaults"
            )
    return where, spec.task_defaults


def registry_profile(catalog: Catalog, name: str, _chain: tuple[str, ...] = ()) -> ResolvedProfile:
    """The registry's profile `name` (an existing one), on top of the profile it `extends`, if any."""
    base, where = catalog.profile(name), catalog.source("profiles", name)
    own = ResolvedProfile(
        [Layer(f"{where}: defaults", base.defaults)],
        [Layer(where, base.set)],
        base,
        (_task_defaults(catalog, base, where),),
    )
    if base.extends is None:
        return own
    return _extend(catalog, base.extends, own, where, "extends", (*_chain, name))


def _extend(
    catalog: Catalog, parent: str, child: ResolvedProfile, where: str, field: str, chain: tuple[str, ...]
) -> ResolvedProfile:
    """`child`'s layers on top of the registry profile `parent`'s: each of the child's entries wins."""
    known = catalog.names("profiles")
    if parent not in known:
        raise SpecError(where, f"unknown profile {parent!r}; known: {', '.join(known)}", field)
    if parent in chain:
        raise SpecError(where, f"profiles extend in a circle: {' -> '.join((*chain, parent))}", field)
    base = registry_profile(catalog, parent, chain)
    own = child.spec
    merged = base.spec.model_copy(
        update={
            "seeds": own.seeds if own.seeds is not None else base.spec.seeds,
            "iterations": own.iterations if own.iterations is not None else base.spec.iterations,
            "description": own.description or base.spec.description,
        }
    )
    return ResolvedProfile(
        [*base.defaults, *child.defaults],
        [*base.budget, *child.budget],
        merged,
        (*base.task_defaults, *child.task_defaults),
    )


def resolve_profile(catalog: Catalog, exp: ExperimentSpec, name: str, source: str) -> ResolvedProfile:
    """The registry's profile merged with the experiment's own entry of the same name; an entry with
    no registry profile of that name may `extend` one."""
    known = set(catalog.names("profiles")) | set(exp.profiles)
    if name not in known:
        raise SpecError("--profile", f"unknown profile {name!r}; known: {', '.join(sorted(known))}")
    own = exp.profiles.get(name)
    where = f"{source}: profiles.{name}"
    if own is None:
        return registry_profile(catalog, name)
    entry = ResolvedProfile(
        [Layer(f"{where}.defaults", own.defaults)],
        [Layer(source, own.set)],
        own,
        (_task_defaults(catalog, own, where),),
    )
    if name in catalog.names("profiles"):
        if own.extends is not None:
            raise SpecError(
                source,
                f"this entry already builds on the registry's profile {name!r}; "
                "extends is for a profile of another name",
                f"profiles.{name}.extends",
            )
        return _extend(catalog, name, entry, source, f"profiles.{name}", ())
    if own.extends is not None:
        return _extend(catalog, own.extends, entry, source, f"profiles.{name}.extends", ())
    return entry


def expand(
    catalog: Catalog,
    experiment: str,
    profile: str | None = None,
    cli_sets: dict[str, Any] | None = None,
) -> list[RunSpec]:
    """Every RunSpec of an experiment under a profile (default: the experiment's), group x task x method x seed."""
    exp = catalog.experiment(experiment)
    profile = profile or exp.default_profile
    source = catalog.source("experiments", experiment)
    check_names(catalog, exp, source)
    resolved = resolve_profile(catalog, exp, profile, source)
    prof = resolved.spec
    # by run name: a run two groups hold (a group adding seeds to another's task x method) is listed
    # once; one name for two specs (groups that differ in `set` but not in variant) is an error
    runs: dict[str, tuple[RunSpec, int]] = {}
    for gi, group in enumerate(exp.groups):
        inner = (Layer(source, exp.set), Layer(f"{source}: groups[{gi}]", group.set))
        pin = _group_pin(catalog, group, profile, source, gi, cli_sets)
        for task in group.tasks:
            layers = resolved.around(*inner, task=task)
            if cli_sets:
                layers.append(Layer("--set", cli_sets))
            iterations = task_iterations(prof, task, exp.iterations)
            for method in group.methods:
                for seed in group_seeds(prof, exp, group):
                    run = resolve_run(
                        catalog,
                        experiment=exp.name,
                        profile=profile,
                        task=task,
                        method=method,
                        seed=seed,
                        layers=layers,
                        iterations=iterations,
                        variant=group.variant,
                        residual_from=group.residual_from,
                        residual_alias=pin(method, seed),
                    )
                    other, ogi = runs.setdefault(run.run_name, (run, gi))
                    if other.hash != run.hash:
                        raise SpecError(
                            source,
                            f"groups[{ogi}] and groups[{gi}] both hold {run.run_name} with different "
                            f"specs ({other.hash}, {run.hash}); give one a variant",
                        )
    return [run for run, _ in runs.values()]


def group_seeds(prof: ProfileSpec, exp: ExperimentSpec, group: GroupSpec | None) -> list[int]:
    """The seeds a group runs: the profile's, else the group's own, else the experiment's."""
    if prof.seeds is not None:
        return prof.seeds
    return (group.seeds if group is not None else None) or exp.seeds


def _group_pin(
    catalog: Catalog,
    group: GroupSpec,
    profile: str,
    source: str,
    gi: int,
    cli_sets: dict[str, Any] | None = None,
) -> Callable[[str, int], str]:
    """(method, seed) -> the residual alias of a group's runs: `latest`, or the pinned source run's
    (the source experiment expanded under the same profile and command-line overrides)."""
    if group.residual_run_in is None:
        return lambda method, seed: "latest"
    field = f"groups[{gi}].residual_run_in"
    runs = pinnable_runs(catalog, group.residual_run_in, profile, source, field, cli_sets)

    def pin(method: str, seed: int) -> str:
        try:
            return pinned_alias(runs, group.residual_run_in, group.residual_from, method, seed)
        except KeyError as err:
            raise SpecError(source, f"{err.args[0]} under profile {profile!r}", field) from None

    return pin


def pinnable_runs(
    catalog: Catalog,
    experiment: str,
    profile: str,
    source: str,
    field: str,
    cli_sets: dict[str, Any] | None = None,
) -> dict[tuple[str, str, int], str]:
    """Spec hash of each plain (task, method, seed) run of `experiment` under `profile`: the runs whose
    registered residuals a group with `residual_run_in: experiment` starts from."""
    if any(g.residual_run_in for g in catalog.experiment(experiment).groups):
        raise SpecError(
            source, f"{experiment} pins residuals itself; name the experiment that trains them", field
        )
    try:
        runs = expand(catalog, experiment, profile, cli_sets)
    except SpecError as err:
        raise SpecError(source, f"{experiment} under profile {profile!r}: {err}", field) from None
    return {(r.task.name, r.method.name, r.seed): r.hash for r in runs if r.variant == r.method.name}


def pinned_alias(
    runs: dict[tuple[str, str, int], str], experiment: str, task: str, method: str, seed: int
) -> str:
    """`run:<hash>` of the source run of task x method x seed (KeyError naming what is missing): the
    residual that run registers, whatever else registered a version of the same model since."""
    try:
        return run_alias(runs[(task, method, seed)])
    except KeyError:
        seeds = sorted({s for (t, m, s) in runs if (t, m) == (task, method)})
        have = f"its seeds: {', '.join(map(str, seeds))}" if seeds else f"it has no {task}/{method} runs"
        raise KeyError(
            f"{experiment} has no run {task}/{method}/s{seed} to take a residual from ({have})"
        ) from None


def task_iterations(prof: ProfileSpec, task: str, fallback: dict[str, int] | None = None) -> int | None:
    """Iterations for `task`: the profile's (for every task, or per task), else `fallback[task]`, else None."""
    if isinstance(prof.iterations, int):
        return prof.iterations
    if isinstance(prof.iterations, dict) and task in prof.iterations:
        return prof.iterations[task]
    return (fallback or {}).get(task)


def check_names(catalog: Catalog, exp: ExperimentSpec, source: str) -> None:
    """Every task, method, residual source and iteration key an experiment names exists."""
    tasks, methods = set(catalog.names("tasks")), set(catalog.names("methods"))
    experiments = catalog.names("experiments")
    used_tasks: set[str] = set()
    for gi, group in enumerate(exp.groups):
        for ti, t in enumerate(group.tasks):
            if t not in tasks:
                raise SpecError(
                    source,
                    f"unknown task {t!r}; known: {', '.join(sorted(tasks))}",
                    f"groups[{gi}].tasks[{ti}]",
                )
            used_tasks.add(t)
        for mi, m in enumerate(group.methods):
            if m not in methods:
                raise SpecError(
                    source,
                    f"unknown method {m!r}; known: {', '.join(sorted(methods))}",
                    f"groups[{gi}].methods[{mi}]",
                )
        if group.residual_run_in is not None and group.residual_run_in not in experiments:
            raise SpecError(
                source,
                f"unknown experiment {group.residual_run_in!r}; known: {', '.join(experiments)}",
                f"groups[{gi}].residual_run_in",
            )
        if group.residual_from is not None and group.residual_from not in tasks:
            raise SpecError(
                source,
                f"unknown task {group.residual_from!r}; known: {', '.join(sorted(tasks))}",
                f"groups[{gi}].residual_from",
            )
    iteration_maps = [("iterations", exp.iterations)] + [
        (f"profiles.{n}.iterations", p.iterations)
        for n, p in exp.profiles.items()
        if isinstance(p.iterations, dict)
    ]
    for where, mapping in iteration_maps:
        for t in mapping:
            if t not in used_tasks:
                raise SpecError(
                    source, f"task {t!r} is in no group; tasks here: {', '.join(sorted(used_tasks))}", where
                )


def resolve_single(
    catalog: Catalog,
    task: str,
    method: str,
    seed: int,
    profile: str = DEFAULT_PROFILE,
    cli_sets: dict[str, Any] | None = None,
) -> RunSpec:
    """One ad-hoc run (`caiman run`) outside any experiment: the registry profile's defaults and
    set, then --set."""
    if profile not in catalog.names("profiles"):
        raise SpecError(
            "--profile", f"unknown profile {profile!r}; known: {', '.join(catalog.names('profiles'))}"
        )
    resolved = registry_profile(catalog, profile)
    prof = resolved.spec
    layers = resolved.around(task=task)
    if cli_sets:
        layers.append(Layer("--set", cli_sets))
    iterations = task_iterations(prof, task)
    return resolve_run(
        catalog,
        experiment="adhoc",
        profile=profile,
        task=task,
        method=method,
        seed=seed,
        layers=layers,
        iterations=iterations,
    )


def select(
    runs: list[RunSpec],
    tasks: list[str] | None = None,
    methods: list[str] | None = None,
    seeds: list[int] | None = None,
) -> list[RunSpec]:
    """The runs whose task, method (variant) and seed are all among the given ones (None: any).

    A name or seed the experiment does not have is a SpecError listing the ones it has.
    """
    for option, wanted, have in (
        ("--task", tasks, sorted({r.task.name for r in runs})),
        ("--method", methods, sorted({r.variant for r in runs})),
        ("--seed", seeds, sorted({r.seed for r in runs})),
    ):
        unknown = [w for w in wanted or [] if w not in have]
        if unknown:
            raise SpecError(
                option,
                f"{', '.join(map(str, unknown))} not in experiment {runs[0].experiment!r}; "
                f"it has: {', '.join(map(str, have))}",
            )
    cells = [r for r in runs if (not tasks or r.task.name in tasks) and (not methods or r.variant in methods)]
    chosen = [r for r in cells if not seeds or r.seed in seeds]
    if not chosen:  # each exists, but not together (a group's own seeds)
        by_cell: dict[str, list[int]] = {}
        for r in cells:
            by_cell.setdefault(f"{r.task.name}/{r.variant}", []).append(r.seed)
        have = "; ".join(f"{cell}: {', '.join(map(str, s))}" for cell, s in by_cell.items())
        raise SpecError(
            "--seed" if by_cell else "--method",
            f"no run of experiment {runs[0].experiment!r} matches the selection; "
            + (f"its seeds: {have}" if by_cell else "no such task x method"),
        )
    return chosen
