"""Statistics of eval curves and final scores (numpy/pandas only), following rliable's conventions.

- Curves: mean and population std (ddof=0) over seeds at each evaluated iteration.
- IQM: interquartile mean, `scipy.stats.trim_mean(x, 0.25)` on the pooled scores (reimplemented here).
- Confidence intervals: stratified bootstrap (seeds resampled with replacement within each task),
  percentile interval, a fixed seed per statistic so reports are byte-identical.
- Probability of improvement P(X > Y): Mann-Whitney U / (n_x n_y), ties count 1/2, averaged over tasks.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np
import pandas as pd

BOOTSTRAP_SEED = 20250101
BOOTSTRAP_REPS = 50_000  # rliable's default
CONFIDENCE = 0.95
REACH_TOLERANCE = 1e-9

Interval = tuple[float, float, float]  # point, low, high
NAN_INTERVAL: Interval = (float("nan"), float("nan"), float("nan"))


# --------------------------------------------------------------------------- curves


def mean_curves(histories: pd.DataFrame) -> pd.DataFrame:
    """Per (task, variant, iteration): mean, std (ddof=0) and number of seeds, from tidy rows with a success."""
    rows = histories.dropna(subset=["iteration", "success"])
    if rows.empty:
        return pd.DataFrame(columns=["task", "variant", "iteration", "mean", "std", "n"])
    grouped = rows.groupby(["task", "variant", "iteration"], sort=False)["success"]
    out = grouped.agg(mean="mean", std=lambda s: float(np.std(s.to_numpy(dtype=float))), n="size")
    out = out.reset_index()
    out["iteration"] = out["iteration"].astype(int)
    return out.sort_values(["task", "variant", "iteration"], kind="stable").reset_index(drop=True)


def first_reach(iterations: Sequence[float], mean: Sequence[float], threshold: float) -> int | None:
    """The first iteration at which the mean curve is >= threshold, or None if it never is."""
    it, m = np.asarray(iterations, dtype=float), np.asarray(mean, dtype=float)
    hits = np.flatnonzero(m >= threshold - REACH_TOLERANCE)
    return int(it[hits[0]]) if hits.size else None


def normalised_auc(iterations: Sequence[float], mean: Sequence[float]) -> float:
    """Trapezoid area under the mean curve divided by the iteration span (in [0, 1]); NaN under 2 points."""
    it, m = np.asarray(iterations, dtype=float), np.asarray(mean, dtype=float)
    if it.size < 2 or it[-1] == it[0]:
        return float("nan")
    return float(np.sum((it[1:] - it[:-1]) * (m[1:] + m[:-1]) / 2.0) / (it[-1] - it[0]))


def final_scores(histories: pd.DataFrame) -> pd.DataFrame:
    """Per (task, variant, seed): the success at the run's last evaluated iteration."""
    rows = histories.dropna(subset=["iteration", "success"]).sort_values("iteration", kind="stable")
    last = rows.groupby(["task", "variant", "seed"], sort=False).tail(1)
    return last[["task", "variant", "seed", "iteration", "success"]].reset_index(drop=True)


# --------------------------------------------------------------------------- aggregates


def trim_mean(x: np.ndarray, proportion: float = 0.25, axis: int = -1) -> np.ndarray | float:
    """scipy.stats.trim_mean: drop int(proportion * n) of the sorted values at each end, average the rest."""
    a = np.sort(np.asarray(x, dtype=float), axis=axis)
    n = a.shape[axis]
    cut = int(proportion * n)
    kept = np.take(a, np.arange(cut, n - cut), axis=axis)
    return np.mean(kept, axis=axis)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all scores pooled (rliable's `aggregate_iqm`)."""
    flat = np.asarray(scores, dtype=float).ravel()
    return float(trim_mean(flat)) if flat.size else float("nan")


def poi(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) with ties counted 1/2: the Mann-Whitney U statistic of x over y divided by n_x n_y."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size == 0 or y.size == 0:
        return float("nan")
    gt = (x[:, None] > y[None, :]).mean()
    eq = (x[:, None] == y[None, :]).mean()
    return float(gt + 0.5 * eq)


def mean_poi(xs: Sequence[np.ndarray], ys: Sequence[np.ndarray]) -> float:
    """P(X > Y) averaged over the tasks where both have scores (rliable's `probability_of_improvement`)."""
    values = [poi(x, y) for x, y in zip(xs, ys, strict=True) if len(x) and len(y)]
    return float(np.mean(values)) if values else float("nan")


def rng_for(key: str, seed: int = BOOTSTRAP_SEED) -> np.random.Generator:
    """A generator fixed by the bootstrap seed and a statistic's name, independent of evaluation order."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(key.encode())]))


def resample(scores: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, n) bootstrap resamples of one task's seeds, with replacement."""
    return scores[rng.integers(0, scores.size, size=(reps, scores.size))]


def percentile_interval(point: float, dist: np.ndarray, confidence: float = CONFIDENCE) -> Interval:
    """The point estimate and the percentile bootstrap interval of its distribution."""
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(dist, [tail, 100.0 - tail])
    return float(point), float(lo), float(hi)


def iqm_interval(
    scores_by_task: Sequence[np.ndarray], key: str, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED
) -> Interval:
    """IQM of the pooled scores with a stratified-bootstrap percentile CI (seeds resampled per task)."""
    tasks = [np.asarray(s, dtype=float) for s in scores_by_task if len(s)]
    if not tasks:
        return NAN_INTERVAL
    rng = rng_for(key, seed)
    pooled = np.concatenate([resample(s, reps, rng) for s in tasks], axis=1)
    return percentile_interval(iqm(np.concatenate(tasks)), trim_mean(pooled, axis=1))


def poi_interval(
    xs: Sequence[np.ndarray],
    ys: Sequence[np.ndarray],
    key: str,
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """Mean P(X > Y) over tasks with a CI from resampling X's and Y's seeds independently within each task."""
    pairs = [
        (np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        for x, y in zip(xs, ys, strict=True)
        if len(x) and len(y)
    ]
    if not pairs:
        return NAN_INTERVAL
    rng = rng_for(key, seed)
    total = np.zeros(reps)
    for x, y in pairs:
        xb, yb = resample(x, reps, rng), resample(y, reps, rng)
        total += _poi_rows(xb, yb)
    point = float(np.mean([poi(x, y) for x, y in pairs]))
    return percentile_interval(point, total / len(pairs))


def _poi_rows(xb: np.ndarray, yb: np.ndarray) -> np.ndarray:
    """P(X > Y) of each row pair of two (reps, n) arrays."""
    diff = xb[:, :, None] - yb[:, None, :]
    return (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))


# --------------------------------------------------------------------------- the summary


SUMMARY_COLUMNS = [
    "task",
    "variant",
    "label",
    "seeds",
    "seeds_expected",
    "final_mean",
    "final_std",
    "iter_50",
    "iter_80",
    "auc",
    "iqm",
    "iqm_lo",
    "iqm_hi",
    "poi",
    "poi_lo",
    "poi_hi",
]
AGGREGATE_COLUMNS = [
    "variant",
    "label",
    "tasks",
    "seeds",
    "iqm",
    "iqm_lo",
    "iqm_hi",
    "poi",
    "poi_lo",
    "poi_hi",
]


def shared_seeds(expected: pd.DataFrame) -> list[int]:
    """The seeds every task x variant of the expected runs holds, sorted."""
    per_cell = expected.groupby(["task", "variant"], sort=False)["seed"].agg(frozenset)
    return sorted(frozenset.intersection(*per_cell)) if len(per_cell) else []


def _by_cell(finals: pd.DataFrame) -> dict[tuple[str, str], np.ndarray]:
    """(task, variant) -> its runs' final success."""
    return {
        key: grp["success"].to_numpy(dtype=float)
        for key, grp in finals.groupby(["task", "variant"], sort=False)
    }


def summarise(
    expected: pd.DataFrame,
    finished: pd.DataFrame,
    reference: str | None,
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per task x variant and per variant over tasks, from the expected runs and the finished histories.

    `poi` is P(reference > variant) (empty for the reference itself and when no reference is present).
    """
    cells = expected[["task", "variant", "label"]].drop_duplicates(["task", "variant"])
    tasks = list(dict.fromkeys(expected["task"]))
    curves = mean_curves(finished)
    finals = final_scores(finished)
    scores = _by_cell(finals)
    # over tasks, only the seeds every task x variant is expected to run, so that a group's added seeds
    # (paper-fig4's single_wall CAIMAN 3-4) do not weigh one task more for one method
    pooled = _by_cell(finals[finals["seed"].isin(shared_seeds(expected))])
    empty = np.zeros(0)

    def cell_scores(task: str, variant: str, over_tasks: bool = False) -> np.ndarray:
        return (pooled if over_tasks else scores).get((task, variant), empty)

    rows = []
    for cell in cells.itertuples(index=False):
        s = cell_scores(cell.task, cell.variant)
        curve = curves[(curves["task"] == cell.task) & (curves["variant"] == cell.variant)]
        it, mean = curve["iteration"].to_numpy(), curve["mean"].to_numpy()
        compare = reference is not None and cell.variant != reference
        p = (
            poi_interval(
                [cell_scores(cell.task, reference)],
                [s],
                f"poi/{cell.task}/{reference}/{cell.variant}",
                reps,
                seed,
            )
            if compare
            else NAN_INTERVAL
        )
        q = iqm_interval([s], f"iqm/{cell.task}/{cell.variant}", reps, seed)
        n_expected = int(((expected["task"] == cell.task) & (expected["variant"] == cell.variant)).sum())
        rows.append(
            {
                "task": cell.task,
                "variant": cell.variant,
                "label": cell.label,
                "seeds": int(s.size),
                "seeds_expected": n_expected,
                "final_mean": float(np.mean(s)) if s.size else float("nan"),
                "final_std": float(np.std(s)) if s.size else float("nan"),
                "iter_50": first_reach(it, mean, 0.5),
                "iter_80": first_reach(it, mean, 0.8),
                "auc": normalised_auc(it, mean),
                "iqm": q[0],
                "iqm_lo": q[1],
                "iqm_hi": q[2],
                "poi": p[0],
                "poi_lo": p[1],
                "poi_hi": p[2],
            }
        )
    summary = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    for col in ("iter_50", "iter_80"):
        summary[col] = pd.array(summary[col].tolist(), dtype="Int64")

    agg_rows = []
    for cell in cells.drop_duplicates("variant").itertuples(index=False):
        per_task = [cell_scores(t, cell.variant, over_tasks=True) for t in tasks]
        q = iqm_interval(per_task, f"iqm/all/{cell.variant}", reps, seed)
        p = NAN_INTERVAL
        if reference is not None and cell.variant != reference:
            ref = [cell_scores(t, reference, over_tasks=True) for t in tasks]
            p = poi_interval(ref, per_task, f"poi/all/{reference}/{cell.variant}", reps, seed)
        agg_rows.append(
            {
                "variant": cell.variant,
                "label": cell.label,
                "tasks": sum(1 for s in per_task if s.size),
                "seeds": int(sum(s.size for s in per_task)),
                "iqm": q[0],
                "iqm_lo": q[1],
                "iqm_hi": q[2],
                "poi": p[0],
                "poi_lo": p[1],
                "poi_hi": p[2],
            }
        )
    return summary, pd.DataFrame(agg_rows, columns=AGGREGATE_COLUMNS)
