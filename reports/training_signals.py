"""Windowed means of training metrics per run of one experiment, from the MLflow store, as CSV.

Used for reports/README.md's transfer comparison, where success alone is zero for every run:
    MLFLOW_TRACKING_URI=... python reports/training_signals.py paper-transfer > reports/paper-transfer/training-signals.csv
"""

from __future__ import annotations

import sys

import mlflow
import numpy as np
import pandas as pd

METRICS = ["dynamics/loss", "cai/mean", "train/contact_rate", "train/success_step", "episode/final_distance"]
WINDOWS = [(1, 50), (51, 200), (201, 500), (501, 1000), (1001, 1500), (1501, 2000)]


def signals(experiment: str) -> pd.DataFrame:
    """One row per (run, metric, iteration window): the metric's mean over the window."""
    c = mlflow.MlflowClient()
    exp = c.get_experiment_by_name(experiment)
    if exp is None:
        raise SystemExit(f"error: experiment {experiment!r} is not in {mlflow.get_tracking_uri()}")
    rows = []
    for run in c.search_runs([exp.experiment_id], filter_string="attributes.status = 'FINISHED'"):
        tags = run.data.tags
        for key in METRICS:
            hist = c.get_metric_history(run.info.run_id, key)
            steps = np.array([m.step for m in hist])
            values = np.array([m.value for m in hist])
            for lo, hi in WINDOWS:
                inside = (steps >= lo) & (steps <= hi)
                if inside.any():
                    rows.append(
                        {
                            "task": tags["caiman.task"],
                            "variant": tags["caiman.variant"],
                            "seed": int(tags["caiman.seed"]),
                            "hash": tags["caiman.hash"],
                            "metric": key,
                            "iterations": f"{lo}-{hi}",
                            "mean": float(values[inside].mean()),
                        }
                    )
    return pd.DataFrame(rows).sort_values(["task", "variant", "seed", "metric"], kind="stable")


if __name__ == "__main__":
    signals(sys.argv[1]).to_csv(sys.stdout, index=False, float_format="%.6g")
