"""`caiman transfer`: CAIMAN on a target task with the residual initialised from a registered model.

For the paper's pair (single_wall -> single_wall_random_target) the runs are exactly those of
experiments/paper-transfer.yaml (same hashes, same MLflow experiment), so `caiman sweep
paper-transfer` and `caiman transfer` share and deduplicate their runs.
"""

from __future__ import annotations

from typing import Any

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import (
    Layer,
    check_names,
    group_seeds,
    pinnable_runs,
    pinned_alias,
    resolve_profile,
    resolve_run,
    task_iterations,
)
from caiman.spec import RunSpec, aliased_run

PAPER_EXPERIMENT = "paper-transfer"
PRETRAINED, SCRATCH = "caiman-pretrained", "caiman-scratch"


def transfer_specs(
    catalog: Catalog,
    source: str,
    target: str,
    profile: str | None = None,
    seeds: list[int] | None = None,
    alias: str | None = None,
    scratch: bool = True,
    cli_sets: dict[str, Any] | None = None,
) -> list[RunSpec]:
    """The pretrained-residual runs (and, with `scratch`, the from-scratch comparison) per seed.
    Without `alias`, the paper pair pins each seed's residual as paper-transfer does; others take
    the newest version."""
    for flag, name in (("--from", source), ("--to", target)):
        if name not in catalog.names("tasks"):
            raise SpecError(flag, f"unknown task {name!r}; known: {', '.join(catalog.names('tasks'))}")
    paper = catalog.experiment(PAPER_EXPERIMENT)
    exp_name = (
        PAPER_EXPERIMENT
        if (source, target) == ("single_wall", "single_wall_random_target")
        else (f"transfer-{source}-to-{target}")
    )
    paper_source = catalog.source("experiments", PAPER_EXPERIMENT)
    check_names(catalog, paper, paper_source)
    profile = profile or paper.default_profile
    resolved = resolve_profile(catalog, paper, profile, paper_source)
    prof = resolved.spec
    layers = [*resolved.around(task=target), *([Layer("--set", cli_sets)] if cli_sets else [])]
    iterations = task_iterations(prof, target, paper.iterations)
    gi, group = next(((i, g) for i, g in enumerate(paper.groups) if g.variant == PRETRAINED), (0, None))
    pin = group.residual_run_in if group else None
    if seeds is None:  # the pretrained group's, as `caiman sweep paper-transfer` expands them
        seeds = group_seeds(prof, paper, group)
    pinnable = None
    if alias is None and exp_name == PAPER_EXPERIMENT and pin:
        pinnable = pinnable_runs(
            catalog, pin, profile, paper_source, f"groups[{gi}].residual_run_in", cli_sets
        )
    variants = [(PRETRAINED, source)] + ([(SCRATCH, None)] if scratch else [])
    specs = []
    for variant, residual_from in variants:
        for seed in seeds:
            seed_alias = "latest"  # a scratch run loads nothing: its alias stays the default
            if residual_from and alias is not None:
                seed_alias = alias
            elif residual_from and pinnable is not None:
                try:
                    seed_alias = pinned_alias(pinnable, pin, source, "caiman", seed)
                except KeyError as err:
                    raise SpecError(
                        "--seeds", f"{err.args[0]}; --alias latest or seed<k> takes another version"
                    ) from None
            specs.append(
                resolve_run(
                    catalog,
                    experiment=exp_name,
                    profile=profile,
                    task=target,
                    method="caiman",
                    seed=seed,
                    layers=layers,
                    iterations=iterations,
                    variant=variant,
                    residual_from=residual_from,
                    residual_alias=seed_alias,
                )
            )
    return specs


def residual_hint(catalog: Catalog, spec: RunSpec) -> str:
    """What trains the residual a pretrained spec starts from: the text of the error when it is missing
    ("" where resolve_residual's default says it)."""
    source = spec.residual_from
    if aliased_run(spec.residual_alias) is not None:
        exp = catalog.experiment(spec.experiment) if spec.experiment in catalog.names("experiments") else None
        pins = [g.residual_run_in for g in exp.groups if g.residual_run_in] if exp else []
        if not pins:
            return ""  # resolve_residual's own hint names the run's hash
        return (
            f"its source run {source}/caiman/s{spec.seed} [{spec.profile}] has not finished: `caiman sweep "
            f"{pins[0]} --task {source} --method caiman --seed {spec.seed} --profile {spec.profile}` trains "
            f"it, `caiman restore-residuals reports/{pins[0]}` registers it from an export that carries "
            "it (or pass --alias latest)"
        )
    producers = [
        name
        for name in catalog.names("experiments")
        if any(source in g.tasks and "caiman" in g.methods for g in catalog.experiment(name).groups)
    ]
    trains = (
        " or ".join(f"`caiman sweep {p}`" for p in producers)
        if producers
        else f"`caiman run --task {source} --method caiman`"
    )
    return f"no CAIMAN run on {source} has finished; {trains} trains and registers it"
