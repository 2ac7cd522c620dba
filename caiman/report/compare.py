"""The arms of a finished sweep side by side (what `caiman transfer` ends with): per variant, the
mean final eval success and the mean AUC of the eval-success curve over its seeds, from the store."""

from __future__ import annotations

import math
from dataclasses import dataclass

from caiman.spec import RunSpec


@dataclass(frozen=True)
class Arm:
    """One variant's result over the seeds that have an eval curve in the store."""

    variant: str
    seeds: int
    expected: int
    final: float  # mean over seeds of the success at the last evaluation
    auc: float  # mean over seeds of the area under the curve / iteration span (the report's AUC)


def arms(specs: list[RunSpec]) -> list[Arm]:
    """Each variant of `specs` (in their order) from its runs' eval/success_rate in the store."""
    from caiman.report.data import store_curve
    from caiman.report.stats import normalised_auc
    from caiman.track.query import experiment_runs

    runs = experiment_runs(specs[0].experiment) if specs else None
    by_hash = {} if runs is None else dict(zip(runs["hash"], runs["run_id"], strict=True))
    out = []
    for variant in dict.fromkeys(s.variant for s in specs):
        mine = [s for s in specs if s.variant == variant]
        finals, aucs = [], []
        for spec in mine:
            if spec.hash not in by_hash:
                continue
            curve = store_curve(by_hash[spec.hash]).dropna(subset=["success"])
            if curve.empty:
                continue
            finals.append(float(curve["success"].iloc[-1]))
            aucs.append(normalised_auc(curve["iteration"].tolist(), curve["success"].tolist()))
        out.append(Arm(variant, len(finals), len(mine), _mean(finals), _mean(aucs)))
    return out


def _mean(values: list[float]) -> float:
    kept = [v for v in values if not math.isnan(v)]
    return sum(kept) / len(kept) if kept else float("nan")


def format_arms(found: list[Arm]) -> list[str]:
    """One aligned line per arm: variant, seeds, final success, AUC ('-' where there is none)."""
    width = max([len(a.variant) for a in found] + [7])
    lines = [f"{'variant':<{width}}  seeds  final success  AUC"]
    for a in found:
        final = "-" if math.isnan(a.final) else f"{a.final:.3f}"
        auc = "-" if math.isnan(a.auc) else f"{a.auc:.3f}"
        lines.append(f"{a.variant:<{width}}  {a.seeds}/{a.expected:<3}  {final:<13}  {auc}")
    return lines
