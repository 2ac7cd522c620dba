"""The MLflow store: where it is, a client, experiments created once, retries on a locked sqlite file."""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from caiman.errors import SpecError
from caiman.track.interrupts import guarded

T = TypeVar("T")
DEFAULT_DB = "mlflow.db"
DEFAULT_ARTIFACTS = "mlartifacts"


def tracking_uri() -> str:
    """`MLFLOW_TRACKING_URI`, else an embedded sqlite store `mlflow.db` in the working folder."""
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        return uri
    return f"sqlite:///{Path.cwd() / DEFAULT_DB}"


def sqlite_file(uri: str | None = None) -> Path | None:
    """The database file of an embedded sqlite store (None for a server or another backend)."""
    uri = tracking_uri() if uri is None else uri
    return Path(uri[len("sqlite:///") :]) if uri.startswith("sqlite:///") else None


def store_exists() -> bool:
    """Whether the configured store can be read without creating it: a server, or a sqlite file that
    is there. Read-only commands treat a missing sqlite file as an empty store and leave it missing."""
    db = sqlite_file()
    return db is None or db.is_file()


def store_line() -> str:
    """`store: URI` for a command's stderr, saying when the sqlite file does not exist (yet)."""
    uri = tracking_uri()
    return f"store: {uri}" + ("" if store_exists() else " (no such file: read as empty, not created)")


def store_label(uri: str | None = None) -> str:
    """The store's kind and a location safe to commit: a sqlite file relative to the working folder
    (outside it: only its folder's name), a server's scheme://host:port (no credentials, no path)."""
    from urllib.parse import urlsplit

    uri = tracking_uri() if uri is None else uri
    db = sqlite_file(uri)
    if db is not None:
        try:
            shown = db.resolve().relative_to(Path.cwd().resolve()).as_posix()
        except ValueError:
            shown = f".../{db.parent.name}/{db.name}" if db.parent.name else db.name
        return f"MLflow store (sqlite, {shown})"
    parts = urlsplit(uri)
    if parts.scheme in ("http", "https"):
        host = parts.hostname or ""
        return f"MLflow store (server, {parts.scheme}://{host}{f':{parts.port}' if parts.port else ''})"
    return f"MLflow store ({parts.scheme or 'local files'})"


def artifact_root() -> str | None:
    """Artifact location for new experiments: `mlartifacts/` beside an embedded store; the server's default otherwise."""
    if os.environ.get("MLFLOW_TRACKING_URI", "").startswith(("http://", "https://")):
        return None
    db = sqlite_file()
    # beside the database, not in the working folder: a store kept outside the work tree (a queue's)
    # keeps its models with it whichever checkout ran the sweep
    return ((db.resolve().parent if db is not None else Path.cwd()) / DEFAULT_ARTIFACTS).as_uri()


def retry_locked(fn: Callable[..., T], attempts: int = 30) -> Callable[..., T]:
    """Retry a store call on sqlite's 'database is locked' (concurrent writers), with jittered backoff;
    a stop signal during a call is held until it returns (caiman.track.interrupts)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs) -> T:
        delay = 0.05
        for attempt in range(attempts):
            try:
                return guarded(fn, *args, **kwargs)
            except Exception as exc:  # MlflowException wraps sqlalchemy's OperationalError
                text = str(exc).lower()
                transient = "database is locked" in text or "database table is locked" in text
                transient = transient or "connection refused" in text or "max retries exceeded" in text
                if not transient or attempt == attempts - 1:
                    raise
                time.sleep(delay * (1 + random.random()))
                delay = min(delay * 2, 2.0)
        raise AssertionError("unreachable")

    return wrapper


def quiet_mlflow() -> None:
    """No table-creation INFO lines or download progress bars in caiman's output."""
    import logging

    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    for name in ("mlflow", "alembic"):
        logging.getLogger(name).setLevel(logging.WARNING)


_READY: set[str] = set()


@contextlib.contextmanager
def _file_lock(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def client():
    """An MlflowClient on the configured store (tracking and registry).

    The first access to a new sqlite file creates and migrates its tables; two processes doing that at
    once corrupt the migration, so it happens under a lock file beside the database, once per process.
    """
    from mlflow.tracking import MlflowClient

    quiet_mlflow()
    uri = tracking_uri()
    if not uri.startswith("sqlite:///") or uri in _READY:
        return MlflowClient(tracking_uri=uri, registry_uri=uri)
    db = Path(uri[len("sqlite:///") :])
    with _file_lock(db.with_name(db.name + ".lock")):
        c = MlflowClient(tracking_uri=uri, registry_uri=uri)  # constructing the store migrates it
        c.search_registered_models(max_results=1)
    _READY.add(uri)
    return c


def check_reachable(timeout_s: float = 5.0) -> None:
    """Fail with one line if a remote tracking server does not answer."""
    uri = tracking_uri()
    if uri.startswith("sqlite:///"):
        folder = Path(uri[len("sqlite:///") :]).parent
        if not folder.is_dir():
            raise SpecError("MLFLOW_TRACKING_URI", f"the sqlite store's folder {folder} does not exist")
        return
    if not uri.startswith(("http://", "https://")):
        return
    import urllib.request

    try:
        urllib.request.urlopen(f"{uri.rstrip('/')}/health", timeout=timeout_s)  # noqa: S310 (the user's own server)
    except Exception as exc:
        reason = getattr(exc, "reason", exc)
        raise SpecError("MLFLOW_TRACKING_URI", f"tracking server {uri} is unreachable ({reason})") from None


NOTE_TAG = "mlflow.note.content"  # what the MLflow UI shows as an experiment's description


def catalog_description(name: str) -> str:
    """The `description` of the catalog experiment `name` (built-in or CAIMAN_CATALOG); "" if none."""
    from caiman.catalog import Catalog

    try:
        return Catalog.from_env().experiment(name).description or ""
    except Exception:  # not a catalog experiment (adhoc, tune-*, lowlevel-*) or a broken user folder
        return ""


def ensure_experiment(name: str, description: str | None = None) -> str:
    """The id of the MLflow experiment `name`, created (with an explicit artifact location) if missing.

    `description` (default: the catalog experiment's YAML description) becomes its MLflow description
    when it is created, and is filled in on an existing experiment that has none."""
    c = client()
    get = retry_locked(c.get_experiment_by_name)
    exp = get(name)
    if exp is not None:
        if exp.lifecycle_stage == "deleted":
            retry_locked(c.restore_experiment)(exp.experiment_id)
        if not exp.tags.get(NOTE_TAG):
            text = catalog_description(name) if description is None else description
            if text:
                retry_locked(c.set_experiment_tag)(exp.experiment_id, NOTE_TAG, text)
        return exp.experiment_id
    text = catalog_description(name) if description is None else description
    tags = {"caiman.experiment": name, **({NOTE_TAG: text} if text else {})}
    try:
        root = artifact_root()
        location = f"{root}/{name}" if root else None
        return retry_locked(c.create_experiment)(name, artifact_location=location, tags=tags)
    except Exception:
        exp = get(name)  # another process created it first
        if exp is None:
            raise
        return exp.experiment_id
