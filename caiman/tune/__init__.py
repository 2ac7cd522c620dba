"""Hyperparameter search (`caiman tune`): Optuna over dotted spec paths, one MLflow run per trial.

One job a module:

- `space`: the search-space file (YAML): its models, loading and validation, the runs it selects.
- `storage`: the Optuna side of a study: storage, pruner, sampler, stale and counted trials.
- `worker`: one worker: the job it carries, the objective that trains one trial, its optimise loop.
- `results`: what a study reports: `TuneResult` and a line per finished trial.
- `driver`: `tune()`: creates or continues the study, runs the workers, writes the best overlay.

None of them imports optuna, mlflow, torch or the trainer at module level (`caiman tune --help`
stays fast); the functions import them when they run.
"""

from __future__ import annotations

from caiman.tune.driver import POLL_S, TUNE_DIR, tune
from caiman.tune.results import TrialLines, TuneResult, trial_line
from caiman.tune.space import ParamSpec, SpaceSpec, check_space_fields, load_space
from caiman.tune.storage import _storage, fail_stale_trials
from caiman.tune.worker import INTERMEDIATE_KEY, OBJECTIVE_KEY, auc

__all__ = [
    "INTERMEDIATE_KEY",
    "OBJECTIVE_KEY",
    "POLL_S",
    "TUNE_DIR",
    "ParamSpec",
    "SpaceSpec",
    "TrialLines",
    "TuneResult",
    "_storage",
    "auc",
    "check_space_fields",
    "fail_stale_trials",
    "load_space",
    "trial_line",
    "tune",
]
