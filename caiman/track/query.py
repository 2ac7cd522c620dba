"""Queries of the MLflow store into plain tables (pandas) for status and reports."""

from __future__ import annotations

import pandas as pd

from caiman.track.run import HASH_TAG, HOLDER_TAG, PROGRESS_KEY
from caiman.track.store import client, retry_locked, store_exists

RUN_COLUMNS = [
    "run_id",
    "hash",
    "task",
    "method",
    "variant",
    "seed",
    "profile",
    "status",
    "iteration",
    "last_success",
    "start_time",
    "end_time",
    "holder",
]


def experiment_runs(experiment: str) -> pd.DataFrame:
    """One row per MLflow run of a caiman experiment (empty frame when the experiment does not exist,
    or the sqlite store does not: reading never creates it)."""
    if not store_exists():
        return pd.DataFrame(columns=RUN_COLUMNS)
    c = client()
    exp = retry_locked(c.get_experiment_by_name)(experiment)
    if exp is None:
        return pd.DataFrame(columns=RUN_COLUMNS)
    rows = []
    page_token = None
    while True:
        page = retry_locked(c.search_runs)([exp.experiment_id], max_results=1000, page_token=page_token)
        for run in page:
            tags, metrics = run.data.tags, run.data.metrics
            if HASH_TAG not in tags:
                continue
            rows.append(
                {
                    "run_id": run.info.run_id,
                    "hash": tags[HASH_TAG],
                    "task": tags.get("caiman.task"),
                    "method": tags.get("caiman.method"),
                    "variant": tags.get("caiman.variant"),
                    "seed": int(tags.get("caiman.seed", -1)),
                    "profile": tags.get("caiman.profile"),
                    "status": run.info.status,
                    "iteration": int(metrics.get(PROGRESS_KEY, 0)),
                    "last_success": metrics.get("eval/success_rate"),
                    "start_time": run.info.start_time,
                    "end_time": run.info.end_time,
                    "holder": tags.get(HOLDER_TAG),
                }
            )
        page_token = page.token
        if not page_token:
            break
    return pd.DataFrame(rows, columns=RUN_COLUMNS)


def metric_history(run_id: str, key: str) -> pd.DataFrame:
    """(step, value) of one metric of one run, sorted by step."""
    c = client()
    hist = retry_locked(c.get_metric_history)(run_id, key)
    frame = pd.DataFrame([(m.step, m.value) for m in hist], columns=["step", "value"])
    return frame.sort_values("step", kind="stable").reset_index(drop=True)


def eval_iterations(iterations: int, eval_interval: int) -> list[int]:
    """The iterations a complete run evaluates at: 0, every `eval_interval`, and the last one
    (the trainer's schedule, caiman.learn.trainer.Trainer.train)."""
    return sorted({0, *range(eval_interval, iterations + 1, eval_interval), iterations})


def missing_history(run_id: str, iterations: int, eval_interval: int) -> str | None:
    """Why a run's MLflow history is shorter than its spec implies (None when complete): every
    iteration 0..N must have its progress marker and every scheduled evaluation its success rate."""
    evals = set(metric_history(run_id, "eval/success_rate")["step"].astype(int))
    progress = set(metric_history(run_id, PROGRESS_KEY)["step"].astype(int))
    return short_history(evals, progress, iterations, eval_interval)


def short_history(
    evals: set[int], progress: set[int] | None, iterations: int, eval_interval: int
) -> str | None:
    """The words for a history with evaluations `evals` and progress markers `progress` (None: not
    known, as in an export) that falls short of the schedule; None when it is complete."""
    expected = eval_iterations(iterations, eval_interval)
    got = [it for it in expected if it in evals]
    parts = []
    if len(got) < len(expected):
        parts.append(f"evaluations {len(got)}/{len(expected)}")
    if progress is not None:
        trained = len(progress & set(range(iterations + 1)))
        if trained < iterations + 1:
            parts.append(f"iterations logged {trained}/{iterations + 1}")
    return ", ".join(parts) or None
