"""Windowed means of training metrics per run of one experiment, from the MLflow store, as CSV.

Used for the first reproduction's transfer comparison (reports/archive/first-reproduction/README.md), where
success alone is zero for every run:
    MLFLOW_TRACKING_URI=... python reports/training_signals.py paper-transfer > reports/paper-transfer/training-signals.csv
"""

from __future__ import annotations

import sys

import pandas as pd

from caiman.track.query import experiment_runs, metric_history
from caiman.track.store import tracking_uri

METRICS = ["dynamics/loss", "cai/mean", "train/contact_rate", "train/success_step", "episode/final_distance"]
WINDOWS = [(1, 50), (51, 200), (201, 500), (501, 1000), (1001, 1500), (1501, 2000)]


def signals(experiment: str) -> pd.DataFrame:
    """One row per (run, metric, iteration window): the metric's mean over the window."""
    runs = experiment_runs(experiment)
    if runs.empty:
        raise SystemExit(f"error: experiment {experiment!r} has no runs in {tracking_uri()}")
    rows = []
    for run in runs[runs.status == "FINISHED"].itertuples():
        for key in METRICS:
            hist = metric_history(run.run_id, key)
            for lo, hi in WINDOWS:
                inside = hist.value[hist.step.between(lo, hi)]
                if len(inside):
                    rows.append(
                        {
                            "task": run.task,
                            "variant": run.variant,
                            "seed": int(run.seed),
                            "hash": run.hash,
                            "metric": key,
                            "iterations": f"{lo}-{hi}",
                            "mean": float(inside.mean()),
                        }
                    )
    return pd.DataFrame(rows).sort_values(["task", "variant", "seed", "metric"], kind="stable")


if __name__ == "__main__":
    signals(sys.argv[1]).to_csv(sys.stdout, index=False, float_format="%.6g")
