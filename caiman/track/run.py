"""One MLflow run per RunSpec: found by its hash, created with params and tags, resumed into, finished.

`RunTracker` is the trainer's MetricSink. It writes metrics in batches at checkpoints (steps are
iterations) and uploads the latest checkpoint; it uploads whatever files orchestration hands it (the
pinned Go2 LL policy, evaluation GIFs) and, at the end, the TorchScript HL policy and (CAIMAN) the
residual dynamics model, registered as `residual-<task>`. It only logs files: it knows neither the
simulator nor the trainer (no torch, no caiman.sim).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from caiman.spec import RunSpec
from caiman.track import provenance
from caiman.track.interrupts import INTERRUPTED, held
from caiman.track.store import client, ensure_experiment, retry_locked

HASH_TAG = "caiman.hash"
HOLDER_TAG = "caiman.holder"  # pid@host of the process training the run now (or last)
PROGRESS_KEY = "progress/iteration"
MAX_PARAM_CHARS = 500
_LOOK_UP = object()  # sentinel: RunTracker.open searches for the run itself
MAX_BATCH_METRICS = 1000  # the REST API's limit per log_batch


def flatten(data: Any, prefix: str = "") -> dict[str, str]:
    """Nested dicts to dotted keys; lists and scalars as JSON text."""
    out: dict[str, str] = {}
    if isinstance(data, dict):
        for key, value in data.items():
            out.update(flatten(value, f"{prefix}{key}."))
    else:
        text = data if isinstance(data, str) else json.dumps(data)
        out[prefix.rstrip(".")] = text[:MAX_PARAM_CHARS]
    return out


def run_tags(spec: RunSpec) -> dict[str, str]:
    tags = {
        HASH_TAG: spec.hash,
        "caiman.experiment": spec.experiment,
        "caiman.task": spec.task.name,
        "caiman.method": spec.method.name,
        "caiman.variant": spec.variant,
        "caiman.seed": str(spec.seed),
        "caiman.profile": spec.profile,
        **provenance.provenance_tags(),
    }
    if spec.residual_from:
        tags["caiman.residual_from"] = spec.residual_from
    return tags


def mlflow_run_name(spec: RunSpec) -> str:
    """The MLflow run name of a spec's run (task-variant-s<seed>)."""
    return f"{spec.task.name}-{spec.variant}-s{spec.seed}"


def find_run(experiment_id: str, spec_hash: str, finished: bool = False):
    """The MLflow run of a spec hash in an experiment (the oldest, should a race have made two; with
    `finished`, the oldest FINISHED one), or None."""
    c = client()
    status = " and attributes.status = 'FINISHED'" if finished else ""
    runs = retry_locked(c.search_runs)(
        [experiment_id],
        filter_string=f"tags.`{HASH_TAG}` = '{spec_hash}'{status}",
        order_by=["attributes.start_time ASC"],
    )
    return runs[0] if runs else None


class RunWriter:
    """A MetricSink on one MLflow run (`run_id`): metric rows closed by progress markers, the latest
    checkpoint under `checkpoints/`, and the FAILED or KILLED mark. RunTracker (HL runs) and the low level's
    MlflowLowLevelSink both write through it."""

    def __init__(self, run_id: str):
        self.run_id = run_id
        self.client = client()

    def last_step(self) -> int:
        run = retry_locked(self.client.get_run)(self.run_id)
        return int(run.data.metrics.get(PROGRESS_KEY, -1))

    def log_metrics(self, rows: list[tuple[int, dict[str, float]]]) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        batch: list = []
        for step, row in rows:
            # Batches hold whole rows, each closed by its progress marker: a crash between two
            # batches leaves complete rows only, so a resume (which relogs the rows after the last
            # marker) repeats no step of any metric.
            metrics = [Metric(key, float(value), now, step) for key, value in row.items()]
            metrics.append(Metric(PROGRESS_KEY, float(step), now, step))
            if batch and len(batch) + len(metrics) > MAX_BATCH_METRICS:
                retry_locked(self.client.log_batch)(self.run_id, metrics=batch)
                batch = []
            batch.extend(metrics)
            while len(batch) > MAX_BATCH_METRICS:  # one row wider than a batch: split it, marker last
                retry_locked(self.client.log_batch)(self.run_id, metrics=batch[:MAX_BATCH_METRICS])
                batch = batch[MAX_BATCH_METRICS:]
        if batch:
            retry_locked(self.client.log_batch)(self.run_id, metrics=batch)

    def log_checkpoint(self, path: Path, iteration: int) -> None:
        retry_locked(self.client.log_artifact)(self.run_id, str(path), "checkpoints")
        retry_locked(self.client.set_tag)(self.run_id, "caiman.checkpoint_iteration", str(iteration))

    def fail(self, reason: str, status: str = "FAILED") -> None:
        """End the run FAILED (it broke) or KILLED (it was stopped), `reason` in its error tag."""
        with held():  # a stop signal between the two would leave the run RUNNING with its error tag
            retry_locked(self.client.set_tag)(self.run_id, "caiman.error", reason[:5000])
            retry_locked(self.client.set_terminated)(self.run_id, status)

    def interrupt(self) -> None:
        """A stop signal ended the run: KILLED, not FAILED; the next sweep resumes it from its checkpoint."""
        self.fail(INTERRUPTED, status="KILLED")


class RunTracker(RunWriter):
    """MetricSink writing one RunSpec's results to its MLflow run."""

    def __init__(self, spec: RunSpec, run_id: str):
        super().__init__(run_id)
        self.spec = spec

    @classmethod
    def open(cls, spec: RunSpec, experiment_id: str | None = None, existing: Any = _LOOK_UP) -> RunTracker:
        """Find the run for `spec` (resume) or create it with params, tags and the resolved spec.

        A caller that has just looked the run up passes it as `existing` (or None), sparing a second search.
        """
        exp_id = experiment_id or ensure_experiment(spec.experiment)
        if existing is _LOOK_UP:
            existing = find_run(exp_id, spec.hash)
        c = client()
        if existing is not None:
            retry_locked(c.update_run)(existing.info.run_id, status="RUNNING")
            return cls(spec, existing.info.run_id)
        created = retry_locked(c.create_run)(exp_id, run_name=mlflow_run_name(spec), tags=run_tags(spec))
        tracker = cls(spec, created.info.run_id)
        tracker._log_spec()
        return tracker

    def _log_spec(self) -> None:
        from mlflow.entities import Param

        params = [Param(k, v) for k, v in flatten(self.spec.model_dump(mode="json")).items()]
        for i in range(0, len(params), 100):
            retry_locked(self.client.log_batch)(self.run_id, params=params[i : i + 100])
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "spec.json"
            path.write_text(json.dumps(self.spec.model_dump(mode="json"), indent=2, sort_keys=True))
            retry_locked(self.client.log_artifact)(self.run_id, str(path))

    # ------------------------------------------------------------------ files

    def log_artifact(self, path: Path, folder: str) -> None:
        """Upload one file under `folder` (e.g. an evaluation GIF under `eval`)."""
        retry_locked(self.client.log_artifact)(self.run_id, str(path), folder)

    def log_lowlevel(self, pinned: Path) -> None:
        """The Go2 LL policy this run is pinned to: its folder (policy.pt, spec.json, source.txt) as
        the `lowlevel/` artifacts, and the tag `caiman.lowlevel_policy` (where it came from)."""
        retry_locked(self.client.log_artifacts)(self.run_id, str(pinned), "lowlevel")
        source = (pinned / "source.txt").read_text().strip()
        retry_locked(self.client.set_tag)(self.run_id, "caiman.lowlevel_policy", source)

    # ------------------------------------------------------------------ lifecycle

    def finish(self, policy: Path, dynamics: Path | None = None) -> None:
        """Upload the final policy (a TorchScript file) and the folder of a trained dynamics model
        (None: nothing trained), register the residual (residual methods), mark FINISHED."""
        retry_locked(self.client.log_artifact)(self.run_id, str(policy), "policy")
        if dynamics is not None:
            retry_locked(self.client.log_artifacts)(self.run_id, str(dynamics), "dynamics")
            if self.spec.method.dynamics == "residual":
                from caiman.track.models import register_residual

                register_residual(self.client, self.run_id, self.spec)
        retry_locked(self.client.set_terminated)(self.run_id, "FINISHED")

    def set_tags(self, tags: dict[str, str]) -> None:
        for key, value in tags.items():
            retry_locked(self.client.set_tag)(self.run_id, key, value)


COPIED_TAG = "caiman.copied_from"  # "<experiment>/<run id>" of the run a copy was made from


def copy_finished_run(source_run_id: str, spec: RunSpec, experiment_id: str) -> str:
    """A FINISHED copy of the FINISHED run `source_run_id` (another experiment's run of the same spec
    hash) in `experiment_id`, as `spec` of that experiment: its tags (provenance of the training,
    not of the copy) with this experiment's, every metric's full history, its artifacts, its
    registered residual (residual methods) and its start/end times. Tagged COPIED_TAG; returns the
    new run id. A copy cut off midway is left FAILED, so a later sweep trains or copies it again."""
    from mlflow.entities import Metric

    c = client()
    source = retry_locked(c.get_run)(source_run_id)
    if source.data.tags.get(HASH_TAG) != spec.hash or source.info.status != "FINISHED":
        raise ValueError(f"run {source_run_id} is not a FINISHED run of spec {spec.hash}")
    src_exp = retry_locked(c.get_experiment)(source.info.experiment_id).name
    tags = {k: v for k, v in source.data.tags.items() if k != "mlflow.runName"}
    tags.update({"caiman.experiment": spec.experiment, COPIED_TAG: f"{src_exp}/{source_run_id}"})
    created = retry_locked(c.create_run)(
        experiment_id, run_name=mlflow_run_name(spec), tags=tags, start_time=source.info.start_time
    )
    tracker = RunTracker(spec, created.info.run_id)
    try:
        tracker._log_spec()
        for key in sorted(source.data.metrics):
            history = retry_locked(c.get_metric_history)(source_run_id, key)
            rows = [Metric(m.key, m.value, m.timestamp, m.step) for m in history]
            for i in range(0, len(rows), MAX_BATCH_METRICS):
                retry_locked(c.log_batch)(tracker.run_id, metrics=rows[i : i + MAX_BATCH_METRICS])
        items = retry_locked(c.list_artifacts)(source_run_id)
        with tempfile.TemporaryDirectory() as tmp:
            for item in items:
                if item.path == "spec.json":  # written above, naming this experiment
                    continue
                local = Path(retry_locked(c.download_artifacts)(source_run_id, item.path, tmp))
                if local.is_dir():
                    retry_locked(c.log_artifacts)(tracker.run_id, str(local), item.path)
                else:
                    retry_locked(c.log_artifact)(tracker.run_id, str(local))
        if spec.method.dynamics == "residual" and any(a.path == "dynamics" for a in items):
            from caiman.track.models import register_residual

            register_residual(c, tracker.run_id, spec)
        retry_locked(c.set_terminated)(tracker.run_id, "FINISHED", end_time=source.info.end_time)
    except BaseException:
        tracker.fail(f"copy from {tags[COPIED_TAG]} cut off")
        raise
    return tracker.run_id
