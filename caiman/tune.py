"""Hyperparameter search (`caiman tune`): Optuna over dotted spec paths, one MLflow run per trial.

The search-space file (YAML)::

    tasks: [single_object]          # optional: restrict the experiment's runs (default: all)
    methods: [caiman]               # optional
    seeds: [0]                      # optional
    pruner: median                  # median | hyperband | threshold | none (default median)
    threshold: 0.0                  # only for pruner: threshold — prune while the value is below it
    pruner_warmup_steps: 300        # optional: no pruning before this many iterations of a trial
    pruner_startup_trials: 2        # optional: complete trials before the median pruner prunes
    sampler_seed: 0                 # optional: seeds the TPE sampler (with the worker and trial count)
    enqueue:                        # optional: points tried first (once per study), e.g. the defaults
      - {method.sigma: 0.5}
    params:
      method.sigma: {type: log_float, low: 0.1, high: 2.0}
      method.alpha1: {type: float, low: 0.0, high: 1.0}
      method.K: {type: int, low: 4, high: 32}
      train.policy.activation: {type: categorical, choices: [elu, relu]}

The objective is the mean, over the selected runs (tasks x methods x seeds), of the area under the
eval-success curve (trapezoid over iterations, normalised by the iteration span). The running mean
is reported at every evaluation, so a pruner can stop a trial early.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import socket
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from caiman.catalog import Catalog, DuplicateKeyError, parse_yaml
from caiman.errors import SpecError, from_validation_error
from caiman.orchestrate.expand import expand
from caiman.overrides import SECTIONS, apply
from caiman.report.stats import normalised_auc
from caiman.spec import RunSpec, reject_bool_numbers

TUNE_DIR = Path(".caiman") / "tune"
OBJECTIVE_KEY = "tune/objective"
INTERMEDIATE_KEY = "tune/auc"


# --------------------------------------------------------------------------- space file


class ParamSpec(BaseModel):
    """One distribution over a dotted spec path."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    _no_bool_numbers = model_validator(mode="before")(reject_bool_numbers)

    type: Literal["float", "log_float", "int", "categorical"]
    low: float | None = None
    high: float | None = None
    step: float | None = Field(default=None, description="float/int only: grid step")
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _check(self) -> ParamSpec:
        if self.type == "categorical":
            if not self.choices:
                raise ValueError("categorical needs a non-empty 'choices' list")
            if self.low is not None or self.high is not None or self.step is not None:
                raise ValueError("categorical takes only 'choices' (no low/high/step)")
            if not all(c is None or isinstance(c, bool | int | float | str) for c in self.choices):
                raise ValueError("categorical choices must be scalars (null, bool, int, float or str)")
            return self
        if self.choices is not None:
            raise ValueError(f"{self.type} takes low/high, not 'choices'")
        if self.low is None or self.high is None:
            raise ValueError(f"{self.type} needs 'low' and 'high'")
        if self.low >= self.high:
            raise ValueError(f"low must be < high (got low={self.low}, high={self.high})")
        if self.type == "log_float":
            if self.low <= 0:
                raise ValueError(f"log_float needs low > 0 (got {self.low})")
            if self.step is not None:
                raise ValueError("log_float takes no 'step'")
        if self.type == "int":
            if self.low != int(self.low) or self.high != int(self.high):
                raise ValueError("int needs integer low and high")
            if self.step is not None and (self.step != int(self.step) or self.step < 1):
                raise ValueError("int step must be a positive integer")
        if self.step is not None and self.step <= 0:
            raise ValueError("step must be > 0")
        return self

    def samples(self) -> list[Any]:
        """Values that must all be valid for the field (used to check the key before any trial)."""
        if self.type == "categorical":
            return list(self.choices or [])
        if self.type == "int":
            return [int(self.low), int(self.high)]  # type: ignore[arg-type]
        return [float(self.low), float(self.high)]  # type: ignore[arg-type]

    def suggest(self, trial: Any, name: str) -> Any:
        if self.type == "categorical":
            return trial.suggest_categorical(name, self.choices)
        if self.type == "int":
            step = int(self.step) if self.step is not None else 1
            return trial.suggest_int(name, int(self.low), int(self.high), step=step)  # type: ignore[arg-type]
        return trial.suggest_float(name, self.low, self.high, log=self.type == "log_float", step=self.step)


class SpaceSpec(BaseModel):
    """The search-space file."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    _no_bool_numbers = model_validator(mode="before")(reject_bool_numbers)

    tasks: list[str] | None = None
    methods: list[str] | None = None
    seeds: list[int] | None = None
    pruner: Literal["median", "hyperband", "threshold", "none"] = "median"
    threshold: float = Field(default=0.0, description="pruner 'threshold': prune while the value is below it")
    pruner_startup_trials: int = Field(
        default=2, ge=0, description="median pruner: complete trials before any pruning"
    )
    pruner_warmup_steps: int = Field(
        default=0, ge=0, description="median/hyperband: steps (iterations) of a trial before it may be pruned"
    )
    sampler_seed: int | None = Field(
        default=None, description="seed of the TPE sampler (worker i uses seed + i); none: unseeded"
    )
    enqueue: list[dict[str, Any]] = Field(
        default_factory=list, description="parameter sets tried first (e.g. the current defaults)"
    )
    params: dict[str, ParamSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _enqueued_known(self) -> SpaceSpec:
        for i, point in enumerate(self.enqueue):
            unknown = sorted(set(point) - set(self.params))
            if unknown:
                raise ValueError(
                    f"enqueue[{i}] names {', '.join(unknown)}, not in params; allowed: {', '.join(self.params)}"
                )
        return self


def load_space(path: Path | str) -> SpaceSpec:
    """Read and validate a space file; every error is a SpecError naming the file and the field."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise SpecError(source, "search-space file not found")
    try:
        data = parse_yaml(path.read_text())
    except UnicodeDecodeError:
        raise SpecError(source, "not a text file (not UTF-8)") from None
    except DuplicateKeyError as exc:
        mark = exc.problem_mark
        raise SpecError(source, f"line {mark.line + 1}, column {mark.column + 1}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise SpecError(source, f"not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise SpecError(
            source, "expected a mapping with 'params' (and optionally tasks, methods, seeds, pruner)"
        )
    try:
        space = SpaceSpec.model_validate(data)
    except ValidationError as err:
        err._caiman_model = SpaceSpec  # type: ignore[attr-defined]
        raise from_validation_error(source, err) from None
    for key in space.params:
        section, _, rest = key.partition(".")
        if section not in SECTIONS or not rest:
            raise SpecError(
                source,
                f"parameter key must start with one of {', '.join(s + '.' for s in SECTIONS)}",
                f"params.{key}",
            )
    return space


def check_space_fields(space: SpaceSpec, run: RunSpec, source: str) -> None:
    """Apply every sample value of every parameter to `run`'s parts: unknown or ill-typed keys fail here."""
    for key, param in space.params.items():
        section, _, rest = key.partition(".")
        model = getattr(run, section)
        for value in param.samples():
            apply(model, {rest: value}, source, f"params.{section}")
    for i, point in enumerate(space.enqueue):
        for key, value in point.items():
            section, _, rest = key.partition(".")
            apply(getattr(run, section), {rest: value}, source, f"enqueue[{i}].{section}")


# --------------------------------------------------------------------------- objective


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
class TuneResult:
    study: str
    storage: str
    best_value: float | None
    best_params: dict[str, Any]
    overlay: Path | None
    complete: int
    pruned: int
    failed: int
    best_trial: int | None = None
    trials: list[dict[str, Any]] = field(default_factory=list)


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


def _select(runs: list[RunSpec], space: SpaceSpec) -> list[RunSpec]:
    return [
        r
        for r in runs
        if (space.tasks is None or r.task.name in space.tasks)
        and (space.methods is None or r.method.name in space.methods)
        and (space.seeds is None or r.seed in space.seeds)
    ]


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


POLL_S = 5.0  # how often the driver of parallel workers looks for newly finished trials


def trial_line(trial: Any) -> str:
    """One finished trial in words: number, state, objective value (or the last reported one of a
    pruned trial, and its iteration), and its params."""
    value = trial.value
    where = ""
    if value is None and trial.intermediate_values:
        step = max(trial.intermediate_values)
        value, where = trial.intermediate_values[step], f" at iteration {step}"
    shown = "-" if value is None else f"{value:.4f}"
    params = "  ".join(f"{k}={_short(v)}" for k, v in sorted(trial.params.items()))
    return f"trial {trial.number} {trial.state.name.lower()}: value {shown}{where}  {params}".rstrip()


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


class TrialLines:
    """Echo one line per trial that finished (complete, pruned, failed) since the last look; the
    trials already finished when it was made are not repeated."""

    def __init__(self, study_name: str, storage: str, echo: Callable[[str], None] | None) -> None:
        self.study_name, self.storage, self.echo = study_name, storage, echo
        self.seen: set[int] = set() if echo is None else {t.number for t in self._finished()}

    def _finished(self) -> list[Any]:
        import optuna

        study = optuna.load_study(study_name=self.study_name, storage=_storage(self.storage))
        return [t for t in study.get_trials(deepcopy=False) if t.state.is_finished()]

    def poll(self) -> None:
        if self.echo is None:
            return
        for trial in sorted(self._finished(), key=lambda t: t.number):
            if trial.number not in self.seen:
                self.seen.add(trial.number)
                self.echo(trial_line(trial))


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


def _parent_run(experiment_id: str, study: str, storage: str, space_source: str) -> str:
    from caiman.track.store import client, retry_locked

    c = client()
    found = retry_locked(c.search_runs)(
        [experiment_id],
        filter_string=f"tags.`caiman.study` = '{study}' and tags.`caiman.kind` = 'study'",
        max_results=1,
    )
    if found:
        run_id = found[0].info.run_id
        retry_locked(c.update_run)(run_id, status="RUNNING")
        return run_id
    run = retry_locked(c.create_run)(
        experiment_id,
        run_name=study,
        tags={
            "caiman.study": study,
            "caiman.kind": "study",
            "caiman.storage": storage,
            "caiman.space": space_source,
        },
    )
    return run.info.run_id


def tune(
    experiment: str,
    space_path: Path | str,
    trials: int,
    workers: int = 1,
    study: str | None = None,
    storage: str | None = None,
    profile: str | None = None,
    cli_sets: dict[str, Any] | None = None,
    *,
    catalog: Catalog | None = None,
    overlay: Path | str | None = None,
    echo: Callable[[str], None] | None = print,
) -> TuneResult:
    """Run (or continue) an Optuna study until it holds `trials` complete + pruned trials in total.

    `storage`: None -> journal file `.caiman/tune/<study>.journal`; a string with `://` -> an Optuna RDB
    URL; anything else -> a journal file path. Writes the best params as a flat YAML overlay
    (default `.caiman/tune/<study>.best.yaml`) and prints them through `echo`.
    """
    import optuna

    from caiman.track.store import client, ensure_experiment, retry_locked

    if trials < 1:
        raise SpecError("--trials", f"must be >= 1 (got {trials})")
    if workers < 1:
        raise SpecError("--workers", f"must be >= 1 (got {workers})")
    catalog = catalog or Catalog.from_env()
    cli_sets = dict(cli_sets or {})
    source = str(space_path)
    space = load_space(space_path)
    exp = catalog.experiment(experiment)
    prof_name = profile or exp.default_profile
    runs = _select(expand(catalog, experiment, profile, cli_sets), space)
    if not runs:
        raise SpecError(
            source,
            f"tasks/methods/seeds select no run of experiment {exp.name!r} at profile {prof_name!r}",
        )
    check_space_fields(space, runs[0], source)

    study_name = study or f"{exp.name}-{prof_name}-tune"
    storage_spec = storage or str(TUNE_DIR / f"{study_name}.journal")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    st = optuna.create_study(
        study_name=study_name,
        storage=_storage(storage_spec),
        direction="maximize",
        pruner=_pruner(space),
        load_if_exists=True,
    )
    stale = fail_stale_trials(st)
    if stale and echo is not None:
        echo(f"trials {', '.join(map(str, stale))} were left RUNNING by a dead worker: marked FAIL")
    for point in space.enqueue:
        st.enqueue_trial(point, skip_if_exists=True)
    complete, pruned, _ = _counts(st)
    remaining = max(0, trials - complete - pruned)

    exp_id = ensure_experiment(f"tune-{exp.name}")
    parent = _parent_run(exp_id, study_name, storage_spec, source)
    workers = max(1, min(workers, remaining)) if remaining else 1
    jobs = [
        _Job(
            catalog=catalog,
            experiment=experiment,
            profile=profile,
            cli_sets=cli_sets,
            space=space,
            space_source=source,
            study=study_name,
            storage=storage_spec,
            trials=trials,
            n_trials=remaining // workers + (1 if i < remaining % workers else 0),
            worker=i,
            mlflow_experiment_id=exp_id,
            parent_run_id=parent,
        )
        for i in range(workers)
    ]
    lines = TrialLines(study_name, storage_spec, echo)  # a line per trial as it finishes
    if remaining and workers == 1:
        _work(jobs[0], after_trial=lambda study, trial: lines.poll())
    elif remaining:
        ctx = multiprocessing.get_context("spawn")
        procs = [
            ctx.Process(target=_work, args=(job,), name=f"caiman-tune-{i}") for i, job in enumerate(jobs)
        ]
        for p in procs:
            p.start()
        for p in procs:
            while p.is_alive():
                p.join(timeout=POLL_S)
                lines.poll()
        lines.poll()
        bad = [p.exitcode for p in procs if p.exitcode]
        if bad:
            raise RuntimeError(f"tune workers exited with {bad}")

    st = optuna.load_study(study_name=study_name, storage=_storage(storage_spec))
    complete, pruned, failed = _counts(st)
    best_value: float | None = None
    best_params: dict[str, Any] = {}
    best_number: int | None = None
    out_path: Path | None = None
    c = client()
    if complete:
        best = st.best_trial
        best_value, best_params, best_number = float(best.value), dict(best.params), best.number
        out_path = Path(overlay) if overlay else TUNE_DIR / f"{study_name}.best.yaml"
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text(yaml.safe_dump(best_params, sort_keys=True, default_flow_style=False))
        retry_locked(c.log_metric)(parent, "tune/best_value", best_value)
        retry_locked(c.set_tag)(parent, "caiman.best_trial", str(best_number))
    for name, n in (("complete", complete), ("pruned", pruned), ("failed", failed)):
        retry_locked(c.log_metric)(parent, f"tune/{name}", n)
    retry_locked(c.set_terminated)(parent, "FINISHED")

    result = TuneResult(
        study=study_name,
        storage=storage_spec,
        best_value=best_value,
        best_params=best_params,
        overlay=out_path,
        complete=complete,
        pruned=pruned,
        failed=failed,
        best_trial=best_number,
        trials=[
            {"number": t.number, "state": t.state.name, "value": t.value, "params": dict(t.params)}
            for t in st.get_trials(deepcopy=False)
        ],
    )
    if echo is not None:
        echo(
            f"study {study_name}: {complete} complete, {pruned} pruned, {failed} failed "
            f"(target {trials}; storage {storage_spec})"
        )
        if best_value is None:
            echo("no complete trial yet: no best params")
        else:
            echo(f"best trial {best_number}: value {best_value:.4f}")
            for key, value in sorted(best_params.items()):
                echo(f"  {key}={value}")
            echo(f"overlay: {out_path}  (apply with --set or a profile's set:)")
    return result
