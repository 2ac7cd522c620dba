"""Report statistics against scipy, hand-checked cases and exact bootstrap enumerations."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from caiman.report import stats


def test_trim_mean_matches_scipy() -> None:
    rng = np.random.default_rng(0)
    for n in range(1, 14):
        x = rng.random(n)
        assert stats.trim_mean(x) == pytest.approx(sps.trim_mean(x, 0.25), abs=1e-15)
    x = rng.random((5, 7))
    np.testing.assert_allclose(stats.trim_mean(x, axis=1), sps.trim_mean(x, 0.25, axis=1))


def test_iqm_hand_cases() -> None:
    assert stats.iqm(np.array([1.0, 0.5, 1.0, 0.75])) == 0.875  # drops 0.5 and one 1.0
    assert stats.iqm(np.array([0.25, 0.5, 1.0])) == pytest.approx(1.75 / 3)  # n = 3: nothing dropped
    assert stats.iqm(np.arange(8.0)) == 3.5  # mean of 2, 3, 4, 5
    assert stats.iqm(np.array([[0.0, 1.0], [0.5, 0.5]])) == 0.5  # pooled
    assert np.isnan(stats.iqm(np.zeros(0)))


def test_poi_counts_ties_half_and_equals_mann_whitney() -> None:
    assert stats.poi([1.0, 0.5], [0.5, 0.0]) == 0.875  # 1 + 1 + 1/2 + 1 over 4 pairs
    assert stats.poi([0.3], [0.3]) == 0.5
    rng = np.random.default_rng(1)
    for nx, ny in [(3, 3), (4, 2), (5, 7)]:
        x, y = rng.integers(0, 4, nx) / 4, rng.integers(0, 4, ny) / 4  # plenty of ties
        u = sps.mannwhitneyu(x, y, alternative="greater").statistic
        assert stats.poi(x, y) == pytest.approx(u / (nx * ny))


def test_mean_poi_averages_over_tasks_where_both_have_scores() -> None:
    xs = [np.array([1.0, 1.0]), np.array([0.0]), np.array([0.5])]
    ys = [np.array([0.0]), np.array([1.0]), np.zeros(0)]
    assert stats.mean_poi(xs, ys) == 0.5
    assert np.isnan(stats.mean_poi([np.zeros(0)], [np.ones(2)]))


def _exact_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    order = np.argsort(values, kind="stable")
    cdf = np.cumsum(weights[order]) / weights.sum()
    return float(values[order][np.searchsorted(cdf, q - 1e-12)])


def _exact_band(dist: np.ndarray, low_q: float, high_q: float) -> tuple[float, float]:
    w = np.ones_like(dist)
    return _exact_quantile(dist, w, low_q), _exact_quantile(dist, w, high_q)


def test_stratified_bootstrap_iqm_against_exact_enumeration() -> None:
    a, b = np.array([0.1, 0.4, 0.45, 0.9]), np.array([0.3, 0.8])
    # every stratified resample (4^4 x 2^2), equally likely; IQM of the pooled 6 values
    dist = np.array(
        [
            sps.trim_mean(np.concatenate([a[list(i)], b[list(j)]]), 0.25)
            for i in itertools.product(range(4), repeat=4)
            for j in itertools.product(range(2), repeat=2)
        ]
    )
    point, lo, hi = stats.iqm_interval([a, b], "exact-check")
    assert point == pytest.approx(sps.trim_mean(np.concatenate([a, b]), 0.25))
    lo_band, hi_band = _exact_band(dist, 0.02, 0.03), _exact_band(dist, 0.97, 0.98)
    assert lo_band[0] - 1e-12 <= lo <= lo_band[1] + 1e-12
    assert hi_band[0] - 1e-12 <= hi <= hi_band[1] + 1e-12


def test_bootstrap_equals_a_loop_implementation_on_the_same_draws() -> None:
    tasks = [np.array([0.2, 0.5, 0.9]), np.array([0.1, 0.3, 0.35, 0.7])]
    reps = 500
    rng = stats.rng_for("loop-check")
    draws = [rng.integers(0, t.size, size=(reps, t.size)) for t in tasks]
    dist = [
        sps.trim_mean(np.concatenate([t[d[r]] for t, d in zip(tasks, draws, strict=True)]), 0.25)
        for r in range(reps)
    ]
    expected = np.percentile(dist, [2.5, 97.5])
    _, lo, hi = stats.iqm_interval(tasks, "loop-check", reps=reps)
    assert (lo, hi) == pytest.approx(tuple(expected), abs=1e-12)

    xs, ys = (
        [np.array([0.9, 0.8, 0.4]), np.array([0.6, 0.6])],
        [np.array([0.5, 0.1]), np.array([0.6, 0.2, 0.0])],
    )
    rng = stats.rng_for("poi-loop")
    per_task = []
    for x, y in zip(xs, ys, strict=True):
        dx, dy = rng.integers(0, x.size, size=(reps, x.size)), rng.integers(0, y.size, size=(reps, y.size))
        per_task.append(
            [sps.mannwhitneyu(x[dx[r]], y[dy[r]]).statistic / (x.size * y.size) for r in range(reps)]
        )
    expected = np.percentile(np.mean(per_task, axis=0), [2.5, 97.5])
    point, lo, hi = stats.poi_interval(xs, ys, "poi-loop", reps=reps)
    assert point == pytest.approx(stats.mean_poi(xs, ys))
    assert (lo, hi) == pytest.approx(tuple(expected), abs=1e-12)


def test_bootstrap_is_fixed_by_its_key() -> None:
    scores = [np.array([0.1, 0.5, 0.6, 0.9])]
    assert stats.iqm_interval(scores, "k") == stats.iqm_interval(scores, "k")
    assert stats.iqm_interval([np.array([0.7])], "one") == (0.7, 0.7, 0.7)
    assert all(np.isnan(v) for v in stats.iqm_interval([np.zeros(0)], "none"))
    assert all(np.isnan(v) for v in stats.poi_interval([np.ones(2)], [np.zeros(0)], "none"))


def test_curve_statistics_hand_case() -> None:
    it, mean = [0, 2, 4], [0.0625, 0.5, 0.8125]
    assert stats.first_reach(it, mean, 0.5) == 2
    assert stats.first_reach(it, mean, 0.8) == 4
    assert stats.first_reach(it, mean, 0.9) is None
    assert stats.normalised_auc(it, mean) == 0.46875  # ((0.0625 + 0.5) + (0.5 + 0.8125)) / 4
    assert stats.normalised_auc([0, 100, 300], [0.0, 1.0, 1.0]) == pytest.approx(250 / 300)
    assert np.isnan(stats.normalised_auc([0], [1.0]))


def test_mean_curves_and_final_scores() -> None:
    frame = pd.DataFrame(
        {
            "task": ["t"] * 6,
            "variant": ["v"] * 6,
            "seed": [0, 0, 0, 1, 1, 1],
            "iteration": [0, 2, 4, 0, 2, 4],
            "success": [0.0, 0.5, 1.0, 0.0, 0.25, 0.5],
        }
    )
    curves = stats.mean_curves(frame)
    assert curves["mean"].tolist() == [0.0, 0.375, 0.75]
    assert curves["std"].tolist() == [0.0, 0.125, 0.25]  # ddof = 0
    assert curves["n"].tolist() == [2, 2, 2]
    assert stats.final_scores(frame)["success"].tolist() == [1.0, 0.5]


def test_seeds_one_cell_adds_count_in_its_task_row_only() -> None:
    """Two tasks x two methods on seeds 0-1, and method `a` on task `x` also on seeds 2-3 (a group's own
    seeds): x/a's row uses all four, the aggregate over tasks only the shared seeds 0-1, so `a` weighs
    both tasks alike (pooled over all its runs its IQM would be 0.75, not 0.5)."""
    cells = [("x", "a", s) for s in range(4)] + [("y", "a", 0), ("y", "a", 1)]
    cells += [(t, "b", s) for t in ("x", "y") for s in (0, 1)]
    expected = pd.DataFrame(cells, columns=["task", "variant", "seed"]).assign(label=lambda f: f["variant"])
    success = {
        ("x", "a"): [1.0, 1.0, 1.0, 1.0],
        ("y", "a"): [0.0, 0.0],
        ("x", "b"): [0.5] * 2,
        ("y", "b"): [0.5] * 2,
    }
    finished = expected.assign(iteration=10, success=[success[(t, v)][s] for t, v, s in cells])
    assert stats.shared_seeds(expected) == [0, 1]
    summary, aggregate = stats.summarise(expected, finished, reference="a", reps=200)
    row = summary.set_index(["task", "variant"]).loc[("x", "a")]
    assert (row.seeds, row.seeds_expected, row.final_mean) == (4, 4, 1.0)
    agg = aggregate.set_index("variant")
    assert agg.loc["a", "seeds"] == 4 and agg.loc["a", "iqm"] == 0.5
    assert agg.loc["b", "seeds"] == 4 and agg.loc["b", "poi"] == 0.5  # P(a > b): 1 on x, 0 on y
