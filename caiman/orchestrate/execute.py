"""Execute one RunSpec end to end: its MLflow run, its work folder, training (or resuming), finishing.

A run's local state belongs to exactly one MLflow run: its work folder is `<root>/<hash>/<run id>`,
and its checkpoints record that run id. The same spec in a second experiment (or after its MLflow run
was deleted) therefore trains afresh in a folder of its own; it never adopts another run's checkpoint.
Folders of the older `<root>/<hash>/checkpoint.pt` layout are never read: an unfinished run made
before resumes from the checkpoint uploaded to its own MLflow run. One process trains a run at a
time (caiman.orchestrate.runlock): a second one that reaches it returns BUSY and leaves it alone.
"""

from __future__ import annotations

import os
import tempfile
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from caiman.errors import SpecError
from caiman.orchestrate.checkpoints import intact_checkpoint
from caiman.orchestrate.runlock import Holder, RunBusyError, run_lock
from caiman.paths import workdir_root
from caiman.spec import RunSpec


def run_workdir(spec_hash: str, run_id: str) -> Path:
    """The work folder of one MLflow run of a spec."""
    return workdir_root() / spec_hash / run_id


def check_workdir() -> Path:
    """The work folder root, proven writable without creating anything (a temporary file in its
    nearest existing folder, removed at once); else a SpecError naming CAIMAN_WORKDIR.

    Called before any MLflow run is created, so an unusable folder leaves no run behind."""
    root = workdir_root()
    source = "CAIMAN_WORKDIR" if "CAIMAN_WORKDIR" in os.environ else "work folder"
    existing = root
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    try:
        if not existing.is_dir():
            raise NotADirectoryError(f"{existing} is not a folder")
        with tempfile.NamedTemporaryFile(dir=existing, prefix=".caiman-probe"):
            pass
    except OSError as exc:
        raise SpecError(source, f"cannot write checkpoints to {root}: {exc.strerror or exc}") from None
    return root


def check_backends(specs: list[RunSpec]) -> None:
    """Every spec's train.backend and train.device usable on this machine (the warp extra, a CUDA
    GPU); else a SpecError naming the field. Called before any MLflow run is created."""
    from caiman.sim.backend import check_available

    for backend, device in sorted({(s.train.backend, s.train.device) for s in specs}):
        check_available(backend, device)


@dataclass
class RunOutcome:
    hash: str
    status: str  # FINISHED | FAILED | SKIPPED | BUSY (another process trains it)
    run_id: str | None = None
    final_success: float | None = None
    error: str | None = None
    wall_s: float = 0.0


LAST_SUCCESS_KEY = "eval/last_success_rate"  # passed to progress callbacks only, never logged


def execute(
    spec: RunSpec,
    nthread: int | None = None,
    progress: Callable[[int, dict[str, float]], None] | None = None,
    experiment_id: str | None = None,
    gifs: bool = True,
) -> RunOutcome:
    """Train `spec` into its MLflow run (resuming if it exists); FINISHED runs are skipped, and a run
    another process is training (its lock held) is left to it: BUSY.

    A Go2 run's LL policy is pinned in its work folder and loaded here, once (the resolution is
    caiman.orchestrate.lowlevel_policy's); the trainer uses that one object for training, evaluation
    and the evaluation GIFs (an on_eval hook, when `gifs`)."""
    from caiman.track.run import find_run
    from caiman.track.store import ensure_experiment

    exp_id = experiment_id or ensure_experiment(spec.experiment)
    existing = find_run(exp_id, spec.hash)
    if existing is not None and existing.info.status == "FINISHED":
        return RunOutcome(spec.hash, "SKIPPED", existing.info.run_id)
    fresh_residual = None
    if (
        spec.residual_from and existing is None
    ):  # a missing source model is bad input: fail before creating a run
        from caiman.track.models import resolve_residual

        fresh_residual = resolve_residual(spec.residual_from, spec.residual_alias)
    check_workdir()
    check_backends([spec])
    try:
        with run_lock(run_lock_path(spec.hash, exp_id)):
            return _train_locked(spec, exp_id, fresh_residual, nthread, progress, gifs)
    except RunBusyError as busy:
        return RunOutcome(spec.hash, "BUSY", existing.info.run_id if existing else None, error=str(busy))


def _train_locked(
    spec: RunSpec,
    exp_id: str,
    fresh_residual: tuple[str, Path] | None,
    nthread: int | None,
    progress: Callable[[int, dict[str, float]], None] | None,
    gifs: bool,
) -> RunOutcome:
    """With the run's lock held: the run as the store holds it now (no other process can change it),
    skipped if it finished meanwhile, else trained."""
    from caiman.track.run import find_run

    existing = find_run(exp_id, spec.hash)
    if existing is not None and existing.info.status == "FINISHED":
        return RunOutcome(spec.hash, "SKIPPED", existing.info.run_id)
    if existing is not None:
        fresh_residual = None
    elif spec.residual_from and fresh_residual is None:  # its run was deleted since the first look
        from caiman.track.models import resolve_residual

        fresh_residual = resolve_residual(spec.residual_from, spec.residual_alias)
    return _train(spec, exp_id, existing, fresh_residual, nthread, progress, gifs)


def run_lock_path(spec_hash: str, experiment_id: str) -> Path:
    """The lock file of a spec's run in an experiment: one per (experiment, hash), so it also covers
    the moment before the run exists."""
    return workdir_root() / ".locks" / f"{spec_hash}-experiment-{experiment_id}.lock"


def _train(
    spec: RunSpec,
    exp_id: str,
    existing,
    fresh_residual: tuple[str, Path] | None,
    nthread: int | None,
    progress: Callable[[int, dict[str, float]], None] | None,
    gifs: bool,
) -> RunOutcome:
    """Open (or resume) the run and train it, holding its lock; a failure is recorded in the run."""
    from caiman.learn.trainer import Trainer
    from caiman.orchestrate.artifacts import eval_gif_hook, finish_run, gifs_enabled
    from caiman.orchestrate.lowlevel_policy import run_lowlevel_policy
    from caiman.track.run import HOLDER_TAG, RunTracker

    tracker = RunTracker.open(spec, exp_id, existing=existing)
    try:
        # who trains it now, for `caiman status` (a tag: not part of the spec or its hash)
        tracker.set_tags({HOLDER_TAG: str(Holder.this_process())})
        workdir = run_workdir(spec.hash, tracker.run_id)
        workdir.mkdir(parents=True, exist_ok=True)
        if existing is not None:
            intact_checkpoint(tracker, workdir)
        residual = None
        if fresh_residual is not None:
            version, residual = fresh_residual
            tracker.set_tags(
                {"caiman.residual_version": version, "caiman.residual_alias": spec.residual_alias}
            )
        elif spec.residual_from:
            residual = _pinned_residual(spec, tracker)
        lowlevel = run_lowlevel_policy(spec.task, workdir / "lowlevel")
        if lowlevel is not None:
            tracker.log_lowlevel(workdir / "lowlevel")
        on_eval = eval_gif_hook(spec, tracker, lowlevel) if gifs_enabled(gifs) else None
        trainer: Trainer | None = None

        def reported(it: int, metrics: dict[str, float]) -> None:
            # the evaluation at iteration 0 (or the last one before a resume) comes before the first
            # callback: pass it on as LAST_SUCCESS_KEY so a progress line never starts with nothing
            if progress is None:
                return
            if trainer is not None and trainer.evals:
                metrics = {**metrics, LAST_SUCCESS_KEY: trainer.evals[-1][1]}
            progress(it, metrics)

        trainer = Trainer(
            spec,
            workdir,
            sink=tracker,
            nthread=nthread,
            residual_init=residual,
            progress=reported if progress is not None else None,
            owner=tracker.run_id,
            lowlevel_policy=lowlevel,
            on_eval=on_eval,
        )
        # the threads of this attempt (a resumed run may have other ones), for reading its timings
        tracker.set_tags({"caiman.threads": str(trainer.nthread)})
        result = trainer.train()
        finish_run(tracker, trainer)
    except KeyboardInterrupt:
        tracker.interrupt()
        raise
    except Exception as exc:
        tracker.fail("".join(traceback.format_exception(exc))[-4000:])
        return RunOutcome(spec.hash, "FAILED", tracker.run_id, error=f"{type(exc).__name__}: {exc}")
    return RunOutcome(spec.hash, "FINISHED", tracker.run_id, result.final_success, wall_s=result.wall_s)


def _pinned_residual(spec: RunSpec, tracker) -> Path:
    """A resumed transfer run starts from the model version it recorded, not from whatever is newest now."""
    import mlflow

    from caiman.track.models import check_in_store, model_name, resolve_residual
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
