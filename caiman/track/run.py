"""One MLflow run per RunSpec: found by its hash, created with params and tags, resumed into, finished.

`RunTracker` is the trainer's MetricSink. It writes metrics in batches at checkpoints (steps are
iterations), uploads the latest checkpoint, a GIF of one deterministic evaluation episode at each
evaluation, and at the end the TorchScript HL policy and (CAIMAN) the residual dynamics model,
registered as `residual-<task>`.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from caiman.spec import RunSpec
from caiman.track import provenance
from caiman.track.store import client, ensure_experiment, retry_locked

HASH_TAG = "caiman.hash"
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


def find_run(experiment_id: str, spec_hash: str):
    """The MLflow run of a spec hash in an experiment (the oldest, should a race have made two), or None."""
    c = client()
    runs = retry_locked(c.search_runs)(
        [experiment_id],
        filter_string=f"tags.`{HASH_TAG}` = '{spec_hash}'",
        order_by=["attributes.start_time ASC"],
    )
    return runs[0] if runs else None


class RunTracker:
    """MetricSink writing one RunSpec's results to its MLflow run."""

    def __init__(self, spec: RunSpec, run_id: str, gifs: bool = True):
        self.spec = spec
        self.run_id = run_id
        self.gifs = gifs and os.environ.get("CAIMAN_EVAL_GIFS", "1") != "0"
        self.client = client()
        self._lowlevel_logged = False

    @classmethod
    def open(
        cls, spec: RunSpec, experiment_id: str | None = None, gifs: bool = True, existing: Any = _LOOK_UP
    ) -> RunTracker:
        """Find the run for `spec` (resume) or create it with params, tags and the resolved spec.

        A caller that has just looked the run up passes it as `existing` (or None), sparing a second search.
        """
        exp_id = experiment_id or ensure_experiment(spec.experiment)
        if existing is _LOOK_UP:
            existing = find_run(exp_id, spec.hash)
        c = client()
        if existing is not None:
            retry_locked(c.update_run)(existing.info.run_id, status="RUNNING")
            return cls(spec, existing.info.run_id, gifs)
        name = f"{spec.task.name}-{spec.variant}-s{spec.seed}"
        created = retry_locked(c.create_run)(exp_id, run_name=name, tags=run_tags(spec))
        tracker = cls(spec, created.info.run_id, gifs)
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

    # ------------------------------------------------------------------ MetricSink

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
        pinned = path.parent / "lowlevel"
        if pinned.is_dir() and not self._lowlevel_logged:  # the Go2 LL policy this run is pinned to
            retry_locked(self.client.log_artifacts)(self.run_id, str(pinned), "lowlevel")
            source = (pinned / "source.txt").read_text().strip()
            retry_locked(self.client.set_tag)(self.run_id, "caiman.lowlevel_policy", source)
            self._lowlevel_logged = True

    def log_eval(self, iteration: int, result: Any, trainer: Any) -> None:
        if not self.gifs:
            return
        from caiman.sim.render import render_rollout

        with tempfile.TemporaryDirectory() as tmp:
            gif = Path(tmp) / f"eval_{iteration:05d}.gif"
            render_rollout(
                self.spec.task,
                trainer.policy_fn(),
                gif,
                seed=self.spec.seed + 1_000_003,
                lowlevel_policy=trainer.lowlevel_policy,
            )
            retry_locked(self.client.log_artifact)(self.run_id, str(gif), "eval")

    # ------------------------------------------------------------------ lifecycle

    def finish(self, trainer: Any) -> None:
        """Upload the final policy (TorchScript) and residual model, register the residual, mark FINISHED."""
        with tempfile.TemporaryDirectory() as tmp:
            policy = trainer.export_policy(Path(tmp) / "policy.pt")
            retry_locked(self.client.log_artifact)(self.run_id, str(policy), "policy")
            if trainer.dynamics is not None and trainer.dynamics.model.trainable:
                folder = Path(tmp) / "dynamics"
                folder.mkdir()
                trainer.dynamics.save_model(folder / "model.pt")
                retry_locked(self.client.log_artifacts)(self.run_id, str(folder), "dynamics")
                if self.spec.method.dynamics == "residual":
                    from caiman.track.registry import register_residual

                    register_residual(self.client, self.run_id, self.spec)
        retry_locked(self.client.set_terminated)(self.run_id, "FINISHED")

    def fail(self, reason: str) -> None:
        retry_locked(self.client.set_tag)(self.run_id, "caiman.error", reason[:5000])
        retry_locked(self.client.set_terminated)(self.run_id, "FAILED")

    def set_tags(self, tags: dict[str, str]) -> None:
        for key, value in tags.items():
            retry_locked(self.client.set_tag)(self.run_id, key, value)
