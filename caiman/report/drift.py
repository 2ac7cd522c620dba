"""Finished runs whose eval curve from the store differs from the committed export of the same spec
hash. A seed fixes a run, so a difference means the code or its dependencies changed the result;
the report says so instead of silently writing the new curve over the old one."""

from __future__ import annotations

import numpy as np
import pandas as pd

from caiman.report.data import FINISHED, export_runs


def changed_runs(new: pd.DataFrame, previous: pd.DataFrame, experiment: str) -> dict[str, str]:
    """hash -> where its curve first differs, for each run FINISHED in both histories frames of
    `experiment` (floats compared exactly: exports round-trip them)."""
    mine, theirs = _finished_curves(new, experiment), _finished_curves(previous, experiment)
    out = {}
    for spec_hash in sorted(mine.keys() & theirs.keys()):
        where = _first_difference(mine[spec_hash], theirs[spec_hash])
        if where is not None:
            out[spec_hash] = where
    return out


def drift_notes(changed: dict[str, str], previous: str) -> list[str]:
    """One note per changed run, naming the export it disagrees with."""
    return [
        f"run {h} differs from the export it replaces ({previous}) {where}: a seed fixes a run, so the "
        "code or its versions changed this result"
        for h, where in changed.items()
    ]


def _finished_curves(frame: pd.DataFrame, experiment: str) -> dict[str, np.ndarray]:
    runs, curves = export_runs(frame, experiment)
    done = set(runs.loc[runs["status"] == FINISHED, "hash"])
    return {h: c.sort_values("iteration").to_numpy(dtype=float) for h, c in curves.items() if h in done}


def _first_difference(mine: np.ndarray, theirs: np.ndarray) -> str | None:
    if mine.shape != theirs.shape or not np.array_equal(mine[:, 0], theirs[:, 0], equal_nan=True):
        return f"(evaluated at {len(mine)} iterations, the export at {len(theirs)} or others)"
    for row_mine, row_theirs in zip(mine, theirs, strict=True):
        if not np.array_equal(row_mine, row_theirs, equal_nan=True):
            return (
                f"first at iteration {int(row_mine[0])} (success {row_mine[1]:.4g} vs {row_theirs[1]:.4g}, "
                f"final distance {row_mine[2]:.4g} vs {row_theirs[2]:.4g})"
            )
    return None
