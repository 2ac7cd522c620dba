"""The Model Registry: residual dynamics models as `residual-<task>`, for transfer to new tasks.

Each finished CAIMAN run adds one version and the alias `seed<k>`. `latest` is MLflow's reserved
alias for the newest version: `models:/residual-<task>@latest` resolves to it without being set.
"""

from __future__ import annotations

from pathlib import Path

from caiman.errors import SpecError
from caiman.spec import RunSpec
from caiman.track.store import client, retry_locked, tracking_uri


def model_name(task: str) -> str:
    return f"residual-{task}"


def register_residual(c, run_id: str, spec: RunSpec) -> str:
    """A new version of `residual-<task>` from the run's `dynamics/` artifacts; returns the version."""
    name = model_name(spec.task.name)
    try:
        retry_locked(c.create_registered_model)(
            name, description=f"CAIMAN residual dynamics learnt on {spec.task.name}"
        )
    except Exception as exc:
        if "already exists" not in str(exc).lower():
            raise
    # A run resumed after dying between registering and finishing must not add a second version.
    existing = retry_locked(c.search_model_versions)(f"name = '{name}' and run_id = '{run_id}'")
    if existing:
        version = min(existing, key=lambda v: int(v.version))
    else:
        run = retry_locked(c.get_run)(run_id)
        version = retry_locked(c.create_model_version)(
            name,
            source=f"{run.info.artifact_uri}/dynamics",
            run_id=run_id,
            tags={"caiman.hash": spec.hash, "caiman.seed": str(spec.seed), "caiman.profile": spec.profile},
        )
    retry_locked(c.set_registered_model_alias)(name, f"seed{spec.seed}", version.version)
    return str(version.version)


def resolve_residual(task: str, alias: str = "latest", producer_hint: str = "") -> tuple[str, Path]:
    """(version, local path of model.pt) of `residual-<task>@alias`, downloaded from the configured store."""
    import mlflow

    name = model_name(task)
    hint = producer_hint or f"a finished CAIMAN run on {task} registers it (e.g. `caiman sweep smoke`)"
    uri = tracking_uri()
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///") :]).is_file():
        # no store yet: say so without creating one
        raise SpecError("--from", f"no registered model {name}@{alias} ({uri} does not exist); {hint}")
    c = client()
    try:
        mv = retry_locked(c.get_model_version_by_alias)(name, alias) if alias != "latest" else None
        if alias == "latest":
            versions = retry_locked(c.search_model_versions)(f"name = '{name}'")
            if not versions:
                raise LookupError
            mv = max(versions, key=lambda v: int(v.version))
    except Exception:
        raise SpecError("--from", f"no registered model {name}@{alias} in {tracking_uri()}; {hint}") from None
    check_in_store(c, mv)
    local = mlflow.artifacts.download_artifacts(
        artifact_uri=f"models:/{name}/{mv.version}", tracking_uri=tracking_uri()
    )
    return str(mv.version), Path(local) / "model.pt"


def check_in_store(c, mv) -> None:
    """Refuse a model version whose files are not a run's artifacts in this store (a version can be
    registered with any source URI; loading one from elsewhere would load files nobody tracked)."""
    where = f"model {mv.name} version {mv.version}"
    if not mv.run_id:
        raise SpecError("--from", f"{where} has no source run in {tracking_uri()}; refusing to load it")
    try:
        run = retry_locked(c.get_run)(mv.run_id)
    except Exception:
        raise SpecError(
            "--from", f"{where}: its run {mv.run_id} is not in {tracking_uri()}; refusing to load it"
        ) from None
    root = run.info.artifact_uri.rstrip("/")
    if not (mv.source or "").startswith(root + "/"):
        raise SpecError(
            "--from",
            f"{where} points at {mv.source}, outside its run's artifacts ({root}); refusing to load it",
        )
