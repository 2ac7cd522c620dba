"""The Model Registry: residual dynamics models as `residual-<task>` (for transfer to new tasks) and
low-level policies as `lowlevel-<robot>` (default profile) or `lowlevel-<robot>-<profile>`
(caiman.spec.lowlevel.lowlevel_model_name).

Each finished CAIMAN run adds one version and the alias `seed<k>`. `latest` is MLflow's reserved
alias for the newest version: `models:/residual-<task>@latest` resolves to it without being set.
`run:<hash>` names the version registered by the run of that spec hash (its `caiman.hash` tag): an
experiment that pins it gets the same residual whatever else registered a version since.
"""

from __future__ import annotations

from pathlib import Path

from caiman.errors import SpecError
from caiman.spec import RunSpec, aliased_run
from caiman.spec.lowlevel import lowlevel_model_name
from caiman.track.store import client, retry_locked, tracking_uri


def model_name(task: str) -> str:
    return f"residual-{task}"


def register_version(
    c, run_id: str, name: str, folder: str, tags: dict[str, str], seed: int, description: str
) -> str:
    """A new version of model `name` from the run's `folder/` artifacts (one per run), alias
    `seed<k>`; returns the version. Shared by residual dynamics models and low-level policies."""
    try:
        retry_locked(c.create_registered_model)(name, description=description)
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
            name, source=f"{run.info.artifact_uri}/{folder}", run_id=run_id, tags=tags
        )
    retry_locked(c.set_registered_model_alias)(name, f"seed{seed}", version.version)
    return str(version.version)


def resolve_version(
    name: str, alias: str, filename: str, hint: str, field: str, tags: dict[str, str] | None = None
) -> tuple[str, Path]:
    """(version, local path of `filename`) of `name@alias` ('latest': the newest version), downloaded
    from the configured store; a missing model or one from outside the store is a SpecError on `field`.
    With `tags`, only versions carrying all of them count ('latest' and 'run:<hash>' skip the others;
    an alias naming one is a SpecError)."""
    import mlflow

    uri = tracking_uri()
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///") :]).is_file():
        # no store yet: say so without creating one
        raise SpecError(field, f"no registered model {name}@{alias} ({uri} does not exist); {hint}")
    c = client()
    try:
        pinned = aliased_run(alias)
        if alias == "latest" or pinned is not None:
            versions = retry_locked(c.search_model_versions)(f"name = '{name}'")
            if pinned is not None:
                versions = _of_run(versions, pinned)
            versions = [v for v in versions if _has_tags(v, tags)]
            if not versions:
                raise LookupError
            mv = max(versions, key=lambda v: int(v.version))  # runs of one hash train the same weights
        else:
            mv = retry_locked(c.get_model_version_by_alias)(name, alias)
    except Exception:
        raise SpecError(field, f"no registered model {name}@{alias} in {uri}; {hint}") from None
    if not _has_tags(mv, tags):
        have = ", ".join(f"{k}={mv.tags.get(k)!r}" for k in tags or {})
        want = ", ".join(f"{k}={v!r}" for k, v in (tags or {}).items())
        raise SpecError(field, f"{name}@{alias} is version {mv.version} with {have}, not {want}; {hint}")
    check_in_store(c, mv, field)
    local = mlflow.artifacts.download_artifacts(artifact_uri=f"models:/{name}/{mv.version}", tracking_uri=uri)
    return str(mv.version), Path(local) / filename


def _of_run(versions: list, spec_hash: str) -> list:
    """The versions registered for spec hash `spec_hash` (by its run, a copy of it or a restore)."""
    return [v for v in versions if v.tags.get("caiman.hash") == spec_hash]


def _has_tags(mv, tags: dict[str, str] | None) -> bool:
    return all(mv.tags.get(k) == v for k, v in (tags or {}).items())


def model_version(name: str, version: str):
    """The MLflow ModelVersion `name` / `version` of the configured store."""
    return retry_locked(client().get_model_version)(name, version)


def register_residual(c, run_id: str, spec: RunSpec) -> str:
    """A new version of `residual-<task>` from the run's `dynamics/` artifacts; returns the version."""
    return _register_residual(c, run_id, spec.task.name, spec.seed, spec.hash, spec.profile)


def _register_residual(
    c, run_id: str, task: str, seed: int, spec_hash: str, profile: str, extra: dict[str, str] | None = None
) -> str:
    """The one place a residual version gets its tags, for a trained run's and a restored file's alike."""
    tags = {"caiman.hash": spec_hash, "caiman.seed": str(seed), "caiman.profile": profile, **(extra or {})}
    return register_version(
        c, run_id, model_name(task), "dynamics", tags, seed, f"CAIMAN residual dynamics learnt on {task}"
    )


def resolve_residual(task: str, alias: str = "latest", producer_hint: str = "") -> tuple[str, Path]:
    """(version, local path of model.pt) of `residual-<task>@alias`, downloaded from the configured store."""
    pinned = aliased_run(alias)
    hint = producer_hint or (
        f"the {task} CAIMAN run with spec hash {pinned} registers it when it finishes"
        if pinned is not None
        else f"a finished CAIMAN run on {task} registers it (e.g. `caiman sweep smoke`)"
    )
    return resolve_version(model_name(task), alias, "model.pt", hint, "--from")


def resolve_lowlevel(robot: str, alias: str = "latest", profile: str = "default") -> tuple[str, Path]:
    """(version, local path of policy.pt) of `lowlevel_model_name(robot, profile)@alias` ('latest':
    the newest version). Only versions tagged `caiman.profile: <profile>` count: a store written before
    the names were profile-scoped may hold smoke versions under `lowlevel-<robot>`, which are skipped
    (`latest`, `run:<hash>`) or refused (an alias that names one)."""
    if profile == "default":
        hint = (
            f"`caiman lowlevel train --robot {robot}` registers it (a --profile P run registers "
            f"lowlevel-{robot}-P instead, which is never the default)"
        )
    else:
        hint = f"`caiman lowlevel train --robot {robot} --profile {profile}` registers it"
    name = lowlevel_model_name(robot, profile)
    return resolve_version(name, alias, "policy.pt", hint, "--policy", {"caiman.profile": profile})


def check_in_store(c, mv, field: str = "--from") -> None:
    """Refuse a model version whose files are not a run's artifacts in this store (a version can be
    registered with any source URI; loading one from elsewhere would load files nobody tracked)."""
    where = f"model {mv.name} version {mv.version}"
    if not mv.run_id:
        raise SpecError(field, f"{where} has no source run in {tracking_uri()}; refusing to load it")
    try:
        run = retry_locked(c.get_run)(mv.run_id)
    except Exception:
        raise SpecError(
            field, f"{where}: its run {mv.run_id} is not in {tracking_uri()}; refusing to load it"
        ) from None
    root = run.info.artifact_uri.rstrip("/")
    if not (mv.source or "").startswith(root + "/"):
        raise SpecError(
            field,
            f"{where} points at {mv.source}, outside its run's artifacts ({root}); refusing to load it",
        )


RESTORED_EXPERIMENT = "restored-residuals"  # the MLflow experiment holding the runs of restored models
RESTORED_TAG = "caiman.restored_from"


def has_residual(task: str, spec_hash: str) -> bool:
    """Whether the store holds a version of `residual-<task>` registered for spec hash `spec_hash`."""
    versions = retry_locked(client().search_model_versions)(f"name = '{model_name(task)}'")
    return bool(_of_run(versions, spec_hash))


def restore_residual(model: Path, task: str, seed: int, spec_hash: str, profile: str, origin: str) -> str:
    """Register the residual file `model` (a model.pt exported from another store) as a new version
    of `residual-<task>` for spec hash `spec_hash`, so `run:<hash>`, `seed<k>` and `latest` resolve to
    it as to the version its run registered. Its files are the artifacts of a run of its own in the
    RESTORED_EXPERIMENT (tagged RESTORED_TAG = `origin`, and without caiman.hash: it is no training
    run, so no sweep takes or copies it for one); returns the version. A restore cut off midway leaves
    that run FAILED and no version."""
    from caiman.track.store import ensure_experiment

    c = client()
    exp_id = ensure_experiment(RESTORED_EXPERIMENT, "residual models restored from exported reports")
    tags = {
        RESTORED_TAG: origin,
        "caiman.restored_hash": spec_hash,
        "caiman.task": task,
        "caiman.seed": str(seed),
    }
    run = retry_locked(c.create_run)(exp_id, run_name=f"{task}/caiman/s{seed} {spec_hash}", tags=tags)
    run_id = run.info.run_id
    try:
        retry_locked(c.log_artifact)(run_id, str(model), "dynamics")
        version = _register_residual(c, run_id, task, seed, spec_hash, profile, {RESTORED_TAG: origin})
    except BaseException:
        retry_locked(c.set_terminated)(run_id, "FAILED")
        raise
    retry_locked(c.set_terminated)(run_id, "FINISHED")
    return version
