"""Helpers for the report tests (no tests here): real sqlite MLflow stores with synthetic runs."""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

from caiman.catalog import Catalog
from caiman.orchestrate.expand import expand
from caiman.spec import RunSpec

TINY_EXPERIMENT = """\
description: Report tests - two methods on three tasks, four seeds, evaluations at 0, 2 and 4.
default_profile: tiny
seeds: [0, 1, 2, 3]
groups:
  - tasks: [single_object, single_wall, multi_wall]
    methods: [heuristics, caiman]
profiles:
  tiny:
    description: Four iterations, evaluations every two.
    iterations: 4
    set:
      train.eval_interval: 2
"""


# Timed phases logged at every evaluated step of a synthetic run: its compute time is their sum
# times the number of evaluations (the report's train_s).
PHASE_SECONDS = {"perf/collect_s": 30.0, "perf/learn_s": 12.0, "perf/dynamics_s": 3.0, "perf/eval_s": 15.0}


@functools.cache
def _template_db() -> Path:
    """An empty, migrated MLflow sqlite database, made once per test session and copied per store."""
    from mlflow.tracking import MlflowClient

    folder = Path(tempfile.mkdtemp(prefix="caiman-report-db-"))
    atexit.register(shutil.rmtree, folder, True)
    db = folder / "mlflow.db"
    MlflowClient(tracking_uri=f"sqlite:///{db}").search_experiments()
    return db


def use_store(monkeypatch, folder: Path):
    """A fresh store at folder/mlflow.db, made the configured one (MLFLOW_TRACKING_URI); returns a client."""
    from mlflow.tracking import MlflowClient

    folder.mkdir(parents=True, exist_ok=True)
    db = folder / "mlflow.db"
    shutil.copyfile(_template_db(), db)
    uri = f"sqlite:///{db}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.chdir(folder)
    return MlflowClient(tracking_uri=uri)


def use_registry(monkeypatch, folder: Path) -> Path:
    """A user catalog holding the `report-tiny` experiment, on CAIMAN_CATALOG."""
    (folder / "experiments").mkdir(parents=True, exist_ok=True)
    (folder / "experiments" / "report-tiny.yaml").write_text(TINY_EXPERIMENT)
    monkeypatch.setenv("CAIMAN_CATALOG", str(folder))
    return folder


def specs(experiment: str, profile: str | None = None) -> list[RunSpec]:
    return expand(Catalog.from_env(), experiment, profile)


def experiment_id(client, name: str) -> str:
    exp = client.get_experiment_by_name(name)
    return exp.experiment_id if exp else client.create_experiment(name)


def write_run(
    client,
    spec: RunSpec,
    success: Sequence[float],
    status: str = "FINISHED",
    progress: int | None = None,
    iterations: Sequence[int] | None = None,
    profile: str | None = None,
) -> str:
    """One MLflow run tagged like caiman.track.run does, with eval/success_rate at the spec's schedule."""
    from mlflow.entities import Metric

    run = client.create_run(
        experiment_id(client, spec.experiment),
        run_name=spec.run_name,
        tags={
            "caiman.hash": spec.hash,
            "caiman.experiment": spec.experiment,
            "caiman.task": spec.task.name,
            "caiman.method": spec.method.name,
            "caiman.variant": spec.variant,
            "caiman.seed": str(spec.seed),
            "caiman.profile": profile or spec.profile,
        },
    )
    steps = list(iterations) if iterations is not None else eval_steps(spec)[: len(success)]
    metrics = []
    for i, (step, value) in enumerate(zip(steps, success, strict=True)):
        metrics += [
            Metric("eval/success_rate", float(value), 1000 + i, step),
            Metric("eval/final_distance", 1.0 - float(value), 1000 + i, step),
            Metric("progress/iteration", float(step), 1000 + i, step),
            *(Metric(key, seconds, 1000 + i, step) for key, seconds in PHASE_SECONDS.items()),
        ]
    # as a real run logs it: a progress marker at every iteration trained, not only at evaluations
    top = progress if progress is not None else max(steps, default=-1)
    metrics += [Metric("progress/iteration", float(it), 5000, it) for it in range(top + 1) if it not in steps]
    if metrics:
        client.log_batch(run.info.run_id, metrics=metrics)
    if status != "RUNNING":
        client.set_terminated(run.info.run_id, status)
    return run.info.run_id


def eval_steps(spec: RunSpec) -> list[int]:
    """Iterations evaluated by the trainer: 0, every eval_interval, and the last one."""
    t = spec.train
    steps = list(range(0, t.iterations + 1, t.eval_interval))
    return steps if steps[-1] == t.iterations else [*steps, t.iterations]
