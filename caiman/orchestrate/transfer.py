"""`caiman transfer`: CAIMAN on a target task with the residual initialised from a registered model.

For the paper's pair (single_wall -> single_wall_random_target) the runs are exactly those of
experiments/paper-transfer.yaml (same hashes, same MLflow experiment), so `caiman sweep
paper-transfer` and `caiman transfer` share and deduplicate their runs.
"""

from __future__ import annotations

from typing import Any

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import Layer, pinned_alias, resolve_profile, resolve_run, task_iterations
from caiman.spec import RunSpec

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
    profile = profile or paper.default_profile
    profile_layers, prof = resolve_profile(
        catalog, paper, profile, catalog.source("experiments", PAPER_EXPERIMENT)
    )
    layers = [*profile_layers, *([Layer("--set", cli_sets)] if cli_sets else [])]
    seeds = seeds if seeds is not None else (prof.seeds if prof.seeds is not None else paper.seeds)
    iterations = task_iterations(prof, target, paper.iterations)
    pin = next((g.residual_run_in for g in paper.groups if g.variant == PRETRAINED), None)
    variants = [(PRETRAINED, source)] + ([(SCRATCH, None)] if scratch else [])
    specs = []
    for variant, residual_from in variants:
        for seed in seeds:
            seed_alias = "latest"  # a scratch run loads nothing: its alias stays the default
            if residual_from and alias is not None:
                seed_alias = alias
            elif residual_from and exp_name == PAPER_EXPERIMENT and pin:
                where = f"{catalog.source('experiments', PAPER_EXPERIMENT)}: residual_run_in"
                seed_alias = pinned_alias(catalog, pin, source, "caiman", seed, profile, where)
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
