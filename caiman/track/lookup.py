"""Find one tracked run from what a user types: a spec hash, an MLflow run id, or a registered
model version `models:/<name>/<version>` / `models:/<name>@<alias>` (the run that produced it)."""

from __future__ import annotations

import re

from caiman.errors import SpecError
from caiman.track.run import HASH_TAG
from caiman.track.store import client, retry_locked, store_exists, tracking_uri

HASH_RE = re.compile(r"[0-9a-f]{12}")
RUN_ID_RE = re.compile(r"[0-9a-f]{32}")


def find_tracked_run(ref: str, field: str = "RUN"):
    """The MLflow Run `ref` names; a spec hash with several runs takes a FINISHED one, then the newest.
    Anything not found is one SpecError on `field` naming the store."""
    uri = tracking_uri()
    if not store_exists():
        raise SpecError(field, f"no store at {uri}: nothing to play (train a run first)")
    c = client()
    if ref.startswith("models:/"):
        return retry_locked(c.get_run)(_model_run_id(c, ref, field))
    if RUN_ID_RE.fullmatch(ref):
        try:
            return retry_locked(c.get_run)(ref)
        except Exception:
            raise SpecError(field, f"no MLflow run {ref} in {uri}") from None
    if HASH_RE.fullmatch(ref):
        experiments = retry_locked(c.search_experiments)()
        runs = retry_locked(c.search_runs)(
            [e.experiment_id for e in experiments], filter_string=f"tags.`{HASH_TAG}` = '{ref}'"
        )
        if not runs:
            raise SpecError(field, f"no run with spec hash {ref} in {uri}")
        return max(runs, key=lambda r: (r.info.status == "FINISHED", r.info.start_time or 0))
    raise SpecError(
        field, f"expected a 12-hex spec hash, a 32-hex MLflow run id or models:/NAME/VERSION, got {ref!r}"
    )


def _model_run_id(c, ref: str, field: str) -> str:
    body = ref[len("models:/") :]
    name, sep, version = body.partition("/")
    if not sep:
        name, sep, alias = body.partition("@")
        if not sep or not name or not alias:
            raise SpecError(field, f"expected models:/NAME/VERSION or models:/NAME@ALIAS, got {ref!r}")
    try:
        mv = (
            retry_locked(c.get_model_version)(name, version)
            if version
            else retry_locked(c.get_model_version_by_alias)(name, alias)
        )
    except Exception:
        raise SpecError(field, f"no registered model version {ref} in {tracking_uri()}") from None
    if not mv.run_id:
        raise SpecError(field, f"{ref} has no source run in {tracking_uri()}")
    return mv.run_id
