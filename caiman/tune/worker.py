"""One worker of a study: the job it carries, the objective that trains one trial, and its loop.

The objective is the mean, over the selected runs (tasks x methods x seeds), of the area under the
eval-success curve (trapezoid over iterations, normalised by the iteration span). The running mean
is reported at every evaluation, so a pruner can stop a trial early.
"""

from __future__ import annotations

import math
import os
import socket
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import expand
from caiman.report.stats import normalised_auc
from caiman.tune.space import SpaceSpec, _select
from caiman.tune.storage import _pruner, _sampler, _storage

OBJECTIVE_KEY = "tune/objective"
INTERMEDIATE_KEY = "tune/auc"


def auc(evals: list[tuple[int, float]]) -> float:
    """Area under the eval-success curve divided by the iteration span, as the report computes it
    (a single eval counts as its own value, so pruning can start at iteration 0)."""
    if not evals:
        return float("nan")
    if len(evals) == 1 or evals[-1][0] == evals[0][0]:
        return float(evals[-1][1])
    iterations, success = zip(*evals, strict=True)
    return normalised_auc(iterations, success)


@dataclass
class _Job:
    """Everything a worker process needs (picklable for spawn)."""

    catalog: Catalog
    experiment: str
    profile: str | None
    cli_sets: dict[str, Any]
    space: SpaceSpec
    space_source: str
    study: str
    storage: str  # an RDB URL or a journal file path
    trials: int
    n_trials: int  # this worker's share
    worker: int  # index, offsets the sampler seed
    mlflow_experiment_id: str
    parent_run_id: str


def _objective(job: _Job) -> Callable[[Any], float]:
    import optuna

    from caiman.learn.trainer import Trainer
    from caiman.orchestrate.lowlevel_policy import run_lowlevel_policy
    from caiman.track.store import client, retry_locked

    def objective(trial: optuna.Trial) -> float:
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", os.getpid())
        params = {key: p.suggest(trial, key) for key, p in job.space.params.items()}
        c = client()
        mrun = retry_locked(c.create_run)(
            job.mlflow_experiment_id,
            run_name=f"{job.study}-trial-{trial.number}",
            tags={
                "mlflow.parentRunId": job.parent_run_id,
                "caiman.study": job.study,
                "caiman.kind": "trial",
                "caiman.trial": str(trial.number),
                **{f"caiman.param.{k}": str(v) for k, v in params.items()},
            },
        )
        run_id = mrun.info.run_id
        trial.set_user_attr("mlflow_run_id", run_id)
        retry_locked(c.log_batch)(run_id, params=[_param(k, v) for k, v in params.items()])
        state = "FAILED"
        try:
            runs = _select(
                expand(job.catalog, job.experiment, job.profile, {**job.cli_sets, **params}), job.space
            )
            if not runs:
                raise SpecError(job.space_source, "selects no run of the experiment")
            done: list[float] = []
            offset = 0
            last_step = sum(r.train.iterations for r in runs)
            for run in runs:
                with tempfile.TemporaryDirectory(prefix="caiman-tune-") as tmp:
                    holder: dict[str, Any] = {}

                    def progress(
                        it: int, metrics: dict[str, float], _off: int = offset, _h: dict = holder
                    ) -> None:
                        if "eval/success_rate" not in metrics:
                            return
                        current = auc(_h["trainer"].evals)
                        value = (sum(done) + current) / (len(done) + 1)
                        step = _off + it
                        trial.report(value, step=step)
                        retry_locked(c.log_metric)(run_id, INTERMEDIATE_KEY, value, step=step)
                        if (
                            step < last_step and trial.should_prune()
                        ):  # a trial that got to its end is complete
                            raise optuna.TrialPruned(f"pruned at step {step} (value {value:.4f})")

                    lowlevel = run_lowlevel_policy(run.task, Path(tmp) / "lowlevel")
                    trainer = Trainer(
                        run, Path(tmp), sink=None, nthread=1, progress=progress, lowlevel_policy=lowlevel
                    )
                    holder["trainer"] = trainer
                    trainer.train()
                    done.append(auc(trainer.evals))
                offset += run.train.iterations
            value = sum(done) / len(done)
            if math.isnan(value):
                raise RuntimeError("no evaluation happened (objective is NaN)")
            retry_locked(c.log_metric)(run_id, OBJECTIVE_KEY, value)
            state = "COMPLETE"
            return value
        except optuna.TrialPruned:
            state = "PRUNED"
            raise
        finally:
            retry_locked(c.set_tag)(run_id, "caiman.state", state)
            retry_locked(c.set_terminated)(run_id, "FAILED" if state == "FAILED" else "FINISHED")

    return objective


def _param(key: str, value: Any):
    from mlflow.entities import Param

    return Param(key, str(value)[:500])


def _work(job: _Job, after_trial: Callable[[Any, Any], None] | None = None) -> None:
    """One worker: optimise toward `job.trials` finished (complete + pruned) trials in the study;
    `after_trial(study, trial)` runs after each of its trials (in this process only)."""
    import optuna
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=job.study, storage=_storage(job.storage), pruner=_pruner(job.space))
    study.sampler = _sampler(job.space, job.worker, len(study.get_trials(deepcopy=False)))
    if job.n_trials <= 0:
        return
    study.optimize(
        _objective(job),
        n_trials=job.n_trials,
        callbacks=[
            MaxTrialsCallback(job.trials, states=(TrialState.COMPLETE, TrialState.PRUNED)),
            *([after_trial] if after_trial is not None else []),
        ],
        catch=(Exception,),
        gc_after_trial=False,
    )
