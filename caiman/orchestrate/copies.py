"""`caiman sweep --copy-from OTHER`: a run another experiment of the store has FINISHED under the same
spec hash is copied into this experiment instead of being trained again.

A spec hash covers everything that changes a run's result (the experiment's name is not part of it)
and a seed fixes a run, so such a run is the one this experiment would train; the copy records where
it came from (caiman.track.run.COPIED_TAG) and keeps the training's provenance tags.
"""

from __future__ import annotations

from caiman.errors import SpecError
from caiman.spec import RunSpec


def check_source(other: str, experiment: str) -> str:
    """The store's id of experiment `other`; a SpecError naming --copy-from if the store lacks it or
    it is `experiment` itself."""
    from caiman.track.store import client, retry_locked, tracking_uri

    if other == experiment:
        raise SpecError("--copy-from", f"{other!r} is the experiment being swept; name another one")
    found = retry_locked(client().get_experiment_by_name)(other)
    if found is None:
        raise SpecError("--copy-from", f"no experiment {other!r} in the store {tracking_uri()}")
    return found.experiment_id


def copy_finished_from(specs: list[RunSpec], other_id: str, experiment_id: str) -> list[RunSpec]:
    """Copy in, and return, the specs without a run in their experiment (`experiment_id`) that the
    experiment `other_id` (check_source's) holds FINISHED; a run started here is resumed, never
    replaced by a copy. The sweep then lists the copies as finished (skipped)."""
    from caiman.track.run import copy_finished_run, find_run

    copied: list[RunSpec] = []
    for spec in specs:
        source = find_run(other_id, spec.hash, finished=True)
        if source is not None and find_run(experiment_id, spec.hash) is None:
            copy_finished_run(source.info.run_id, spec, experiment_id)
            copied.append(spec)
    return copied
