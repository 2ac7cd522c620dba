"""The Optuna side of a study: its storage (RDB URL or journal file), pruner and sampler, and the
bookkeeping of its trials (stale RUNNING trials failed, finished trials counted)."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from caiman.tune.space import SpaceSpec


def _is_url(storage: str) -> bool:
    return "://" in storage


def _storage(spec: str):
    if _is_url(spec):
        return spec
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    Path(spec).parent.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(spec))


def _pruner(space: SpaceSpec):
    import optuna

    if space.pruner == "median":
        return optuna.pruners.MedianPruner(
            n_startup_trials=space.pruner_startup_trials, n_warmup_steps=space.pruner_warmup_steps
        )
    if space.pruner == "hyperband":
        return optuna.pruners.HyperbandPruner(
            min_resource=max(1, space.pruner_warmup_steps) if space.pruner_warmup_steps else "auto"
        )
    if space.pruner == "threshold":
        return optuna.pruners.ThresholdPruner(lower=space.threshold)
    return optuna.pruners.NopPruner()


def _sampler(space: SpaceSpec, worker: int, existing: int):
    """TPE seeded by the space's seed, the worker's index and the trials the study held when the
    worker started: parallel workers and later invocations then draw different points (one seed for
    all would make every worker propose the same ones), and a serial study stays reproducible."""
    import optuna

    seed = None if space.sampler_seed is None else space.sampler_seed + worker + 1000 * existing
    return optuna.samplers.TPESampler(seed=seed)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def fail_stale_trials(study) -> list[int]:
    """Mark RUNNING trials whose worker (this host, recorded pid) is gone as FAIL; return their numbers.

    A killed worker leaves its trial RUNNING forever; failing it lets the study count and refill it.
    Trials of other hosts are left alone (their liveness cannot be checked from here).
    """
    from optuna.trial import TrialState

    host = socket.gethostname()
    stale = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        pid = t.user_attrs.get("pid")
        if t.user_attrs.get("host") == host and isinstance(pid, int) and not _alive(pid):
            study._storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL)
            stale.append(t.number)
    return stale


def _counts(study) -> tuple[int, int, int]:
    from optuna.trial import TrialState

    states = [t.state for t in study.get_trials(deepcopy=False)]
    return (
        states.count(TrialState.COMPLETE),
        states.count(TrialState.PRUNED),
        states.count(TrialState.FAIL),
    )
