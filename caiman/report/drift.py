"""Finished runs whose eval curve from the store differs from the committed export of the same spec
hash. A seed fixes a run, so a difference means the code or its dependencies changed the result;
the report says so instead of silently writing the new curve over the old one."""

from __future__ import annotations

import numpy as np
import pandas as pd

from caiman.report.data import FINISHED

CURVE_COLUMNS = ("iteration", "success", "final_distance")


def changed_runs(new: pd.DataFrame, previous: pd.DataFrame, experiment: str) -> dict[str, str]:
    """hash -> where its curve first differs, for each run FINISHED in both histories frames of
    `experiment` (floats compared exactly: exports round-trip them)."""
    out = {}
    old = _finished(previous, experiment)
    for spec_hash, mine in _finished(new, experiment).groupby("hash", sort=True):
        theirs = old[old["hash"] == spec_hash]
        if theirs.empty:
            continue
        where = _first_difference(_curve(mine), _curve(theirs))
        if where is not None:
            out[str(spec_hash)] = where
    return out


def drift_notes(changed: dict[str, str], previous: str) -> list[str]:
    """One note per changed run, naming the export it disagrees with."""
    return [
        f"run {h} differs from the export it replaces ({previous}) {where}: a seed fixes a run, so the "
        "code or its versions changed this result"
        for h, where in changed.items()
    ]


def _finished(frame: pd.DataFrame, experiment: str) -> pd.DataFrame:
    return frame[(frame["experiment"] == experiment) & (frame["status"] == FINISHED)]


def _curve(rows: pd.DataFrame) -> np.ndarray:
    return rows.sort_values("iteration")[list(CURVE_COLUMNS)].to_numpy(dtype=float)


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
