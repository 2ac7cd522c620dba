"""The study driver, `tune()`: create or continue the study, run its workers (in this process or
spawned), keep its MLflow parent run, write the best params as an overlay and print the summary."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import expand
from caiman.tune.results import TrialLines, TuneResult
from caiman.tune.space import _select, check_space_fields, load_space
from caiman.tune.storage import _counts, _pruner, _storage, fail_stale_trials
from caiman.tune.worker import _Job, _work

TUNE_DIR = Path(".caiman") / "tune"
POLL_S = 5.0  # how often the driver of parallel workers looks for newly finished trials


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
