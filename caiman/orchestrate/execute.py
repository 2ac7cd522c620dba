"""Execute one RunSpec end to end: its MLflow run, its work folder, training (or resuming), finishing."""

from __future__ import annotations

import os
import shutil
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from caiman.spec import RunSpec


def workdir_root() -> Path:
    """Local scratch for checkpoints: `CAIMAN_WORKDIR`, else `.caiman/runs` in the working folder."""
    return Path(os.environ.get("CAIMAN_WORKDIR", Path.cwd() / ".caiman" / "runs"))


@dataclass
class RunOutcome:
    hash: str
    status: str  # FINISHED | FAILED | SKIPPED
    run_id: str | None = None
    final_success: float | None = None
    error: str | None = None
    wall_s: float = 0.0


def _fetch_checkpoint(tracker, workdir: Path) -> None:
    """A resumed run on a machine without its local checkpoint takes the uploaded one."""
    target = workdir / "checkpoint.pt"
    if target.exists():
        return
    try:
        import mlflow

        local = mlflow.artifacts.download_artifacts(
            run_id=tracker.run_id,
            artifact_path="checkpoints/checkpoint.pt",
            dst_path=str(workdir / "download"),
            tracking_uri=tracker.client.tracking_uri,
        )
    except Exception:
        return  # none uploaded yet: start from scratch (metrics are deduplicated by step)
    shutil.move(local, target)


def execute(
    spec: RunSpec,
    nthread: int | None = None,
    progress: Callable[[int, dict[str, float]], None] | None = None,
    experiment_id: str | None = None,
    gifs: bool = True,
) -> RunOutcome:
    """Train `spec` into its MLflow run (resuming if it exists); FINISHED runs are skipped."""
    from caiman.learn.trainer import Trainer
    from caiman.track.run import RunTracker, find_run
    from caiman.track.store import ensure_experiment

    exp_id = experiment_id or ensure_experiment(spec.experiment)
    existing = find_run(exp_id, spec.hash)
    if existing is not None and existing.info.status == "FINISHED":
        return RunOutcome(spec.hash, "SKIPPED", existing.info.run_id)
    fresh_residual = None
    if (
        spec.residual_from and existing is None
    ):  # a missing source model is bad input: fail before creating a run
        from caiman.track.registry import resolve_residual

        fresh_residual = resolve_residual(spec.residual_from, spec.residual_alias)
    tracker = RunTracker.open(spec, exp_id, gifs=gifs, existing=existing)
    workdir = workdir_root() / spec.hash
    workdir.mkdir(parents=True, exist_ok=True)
    if existing is not None:
        _fetch_checkpoint(tracker, workdir)
    try:
        residual = None
        if fresh_residual is not None:
            version, residual = fresh_residual
            tracker.set_tags(
                {"caiman.residual_version": version, "caiman.residual_alias": spec.residual_alias}
            )
        elif spec.residual_from:
            residual = _pinned_residual(spec, tracker)
        trainer = Trainer(
            spec, workdir, sink=tracker, nthread=nthread, residual_init=residual, progress=progress
        )
        result = trainer.train()
        tracker.finish(trainer)
    except KeyboardInterrupt:
        tracker.fail("interrupted")
        raise
    except Exception as exc:
        tracker.fail("".join(traceback.format_exception(exc))[-4000:])
        return RunOutcome(spec.hash, "FAILED", tracker.run_id, error=f"{type(exc).__name__}: {exc}")
    return RunOutcome(spec.hash, "FINISHED", tracker.run_id, result.final_success, wall_s=result.wall_s)


def _pinned_residual(spec: RunSpec, tracker) -> Path:
    """A resumed transfer run starts from the model version it recorded, not from whatever is newest now."""
    import mlflow

    from caiman.track.registry import check_in_store, model_name, resolve_residual
    from caiman.track.store import retry_locked

    pinned = retry_locked(tracker.client.get_run)(tracker.run_id).data.tags.get("caiman.residual_version")
    if not pinned:
        version, path = resolve_residual(spec.residual_from, spec.residual_alias)
        tracker.set_tags({"caiman.residual_version": version, "caiman.residual_alias": spec.residual_alias})
        return path
    name = model_name(spec.residual_from)
    check_in_store(tracker.client, retry_locked(tracker.client.get_model_version)(name, pinned))
    local = mlflow.artifacts.download_artifacts(
        artifact_uri=f"models:/{name}/{pinned}",
        tracking_uri=tracker.client.tracking_uri,
    )
    return Path(local) / "model.pt"
