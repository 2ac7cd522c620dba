"""`caiman run`, `sweep`, `status` and `transfer`: training runs into MLflow, and their table."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from caiman.cli.common import State, _fmt_s, console, selected_specs
from caiman.cli.options import MethodOpt, ProfileOpt, SeedOpt, SetOpt, TaskOpt
from caiman.errors import SpecError
from caiman.overrides import parse_set_args
from caiman.track.interrupts import interrupt

if TYPE_CHECKING:
    from caiman.orchestrate.sweep import SweepResult


def run(
    task: Annotated[str, typer.Option("--task", help="task name")],
    method: Annotated[str, typer.Option("--method", help="method name")],
    seed: Annotated[int, typer.Option("--seed")] = 0,
    profile: Annotated[str, typer.Option("--profile", "-p", help="budget profile")] = "paper",
    set_: SetOpt = None,
    threads: Annotated[int | None, typer.Option("--threads", help="CPU threads (default: all cores)")] = None,
    gifs: Annotated[
        bool, typer.Option("--gifs/--no-gifs", help="render an evaluation GIF at each eval")
    ] = True,
) -> None:
    """Train one (task, method, seed) into MLflow experiment `adhoc`, resuming it if it exists."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from caiman.orchestrate.execute import LAST_SUCCESS_KEY, check_backends, check_workdir, execute
    from caiman.orchestrate.expand import resolve_single
    from caiman.track.store import check_reachable

    spec = resolve_single(State.catalog(), task, method, seed, profile, parse_set_args(set_ or []))
    check_backends([spec])
    check_reachable()
    check_workdir()
    last: dict[str, float] = {}
    with Progress(
        TextColumn(f"{spec.run_name} [{spec.hash}]"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    ) as bar:
        job = bar.add_task("train", total=spec.train.iterations, info="")

        def progress(it: int, metrics: dict[str, float]) -> None:
            for key in (LAST_SUCCESS_KEY, "eval/success_rate"):  # this iteration's eval last: it wins
                if key in metrics:
                    last["success"] = metrics[key]
            info = "success " + (f"{last['success']:.2f}" if "success" in last else "-")
            if "cai/mean" in metrics:
                info += f"  cai {metrics['cai/mean']:.2e}"
            info += f"  {metrics.get('perf/steps_per_s', 0):.0f} steps/s"
            bar.update(job, completed=it, info=info)

        outcome = execute(spec, nthread=threads, progress=progress, gifs=gifs)
    if outcome.status in ("FAILED", "BUSY"):
        typer.echo(f"run {spec.hash} {outcome.status}: {outcome.error}", err=True)
        raise typer.Exit(1)
    success = "-" if outcome.final_success is None else f"{outcome.final_success:.3f}"
    typer.echo(
        f"{outcome.status} {spec.run_name} hash={spec.hash} run_id={outcome.run_id} final_success={success}"
    )


def sweep(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    workers: Annotated[int, typer.Option("--workers", "-w", min=1, help="runs in parallel")] = 1,
    threads: Annotated[
        int | None,
        typer.Option(
            "--threads",
            min=1,
            help="threads per run, local executor (default: the cores split over --workers)",
        ),
    ] = None,
    executor: Annotated[str, typer.Option("--executor", help="local | ray")] = "local",
    address: Annotated[
        str | None, typer.Option("--address", help="Ray cluster address (ray executor)")
    ] = None,
    retries: Annotated[int, typer.Option("--retries", min=0, help="retries of a failed run")] = 1,
    set_: SetOpt = None,
    gifs: Annotated[
        bool, typer.Option("--gifs/--no-gifs", help="render an evaluation GIF at each eval")
    ] = True,
    task: TaskOpt = None,
    method: MethodOpt = None,
    seed: SeedOpt = None,
    skip_exported: Annotated[
        Path | None,
        typer.Option(
            "--skip-exported",
            help="an exported histories.csv (reports/EXPERIMENT/histories.csv): its finished runs are not "
            "trained again, e.g. after the store was lost (their models stay missing from this store)",
        ),
    ] = None,
    copy_from: Annotated[
        str | None,
        typer.Option(
            "--copy-from",
            help="another experiment of the store: a run it finished under the same spec hash is copied "
            "in (tagged caiman.copied_from) instead of trained again",
        ),
    ] = None,
) -> None:
    """Run every RunSpec of an experiment: finished ones are skipped, unfinished ones resumed."""
    from caiman.orchestrate.execute import check_backends, check_workdir
    from caiman.orchestrate.sweep import run_local
    from caiman.track.store import check_reachable, ensure_experiment

    if executor not in ("local", "ray"):
        raise SpecError("--executor", f"unknown executor {executor!r}; allowed: local, ray")
    if threads is not None and executor == "ray":
        raise SpecError("--threads", "only for the local executor; Ray splits its CPUs over --workers")
    specs = selected_specs(experiment, profile, set_, task, method, seed)
    if skip_exported is not None:
        specs = _not_exported(specs, skip_exported)
        if not specs:
            return
    check_backends(specs)
    check_reachable()
    check_workdir()
    if copy_from is not None:
        from caiman.orchestrate.copies import check_source, copy_finished_from

        other_id = check_source(copy_from, specs[0].experiment)  # before anything is created
    # created here, from the catalog this command sees (--catalog too), with the YAML's description
    exp_id = ensure_experiment(specs[0].experiment, State.catalog().experiment(experiment).description or "")
    if copy_from is not None:
        copied = copy_finished_from(specs, other_id, exp_id)
        typer.echo(f"{len(copied)} runs copied from {copy_from} (finished there under the same spec)")
    got: list[int] = []

    def on_term(signum, frame):
        got.append(signum)
        interrupt()

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        if executor == "ray":
            from caiman.orchestrate.ray_executor import run_ray

            result = run_ray(specs, address=address, workers=workers, retries=retries, gifs=gifs)
        else:
            from caiman.orchestrate.live import LiveTable

            with LiveTable(console, specs) as live:
                result = run_local(
                    specs, workers=workers, retries=retries, gifs=gifs, on_update=live.update, threads=threads
                )
                live.update(result.states, force=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
    counts = ", ".join(f"{v} {k.lower()}" for k, v in sorted(result.counts().items()))
    typer.echo(f"sweep {specs[0].experiment} [{specs[0].profile}]: {len(specs)} runs: {counts}")
    _exit_for(result, "sweep", sigterm=bool(got))


def _exit_for(result: SweepResult, command: str, sigterm: bool = False) -> None:
    """The exit of a command that ran `result`: 130/143 when it was interrupted (SIGINT/SIGTERM), 1
    when a run FAILED or was KILLED, each unfinished run named on stderr; else it returns."""
    if result.interrupted:
        name = "SIGTERM" if sigterm else "SIGINT"
        typer.echo(
            f"{command} interrupted by {name}: unfinished runs resume from their last checkpoint when the "
            "same command runs again",
            err=True,
        )
        raise typer.Exit(143 if sigterm else 130)
    _echo_left(result)
    if result.failed or result.killed:
        raise typer.Exit(1)


def _echo_left(result: SweepResult) -> None:
    """One stderr line per run a sweep left unfinished: BUSY (another process trains it), FAILED,
    KILLED (a stop signal reached its worker only)."""
    for st in result.busy + result.failed + result.killed:
        typer.echo(f"  {st.status} {st.spec.run_name} [{st.spec.hash}]: {st.error}", err=True)


def _not_exported(specs: list, histories: Path) -> list:
    """`specs` less those FINISHED in the exported `histories` (same experiment), said in one line."""
    from caiman.report.data import finished_hashes

    if not histories.is_file():
        raise SpecError("--skip-exported", f"no such file: {histories}")
    done = finished_hashes(histories, specs[0].experiment)
    left = [s for s in specs if s.hash not in done]
    typer.echo(f"{len(specs) - len(left)} of {len(specs)} runs finished in {histories}: not trained again")
    return left


def status(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    set_: SetOpt = None,
    task: TaskOpt = None,
    method: MethodOpt = None,
    seed: SeedOpt = None,
) -> None:
    """The run table from MLflow: hash, status, iteration reached, last eval success, duration; missing runs too."""
    from caiman.orchestrate.checkpoints import CHECKPOINT
    from caiman.orchestrate.execute import run_workdir
    from caiman.orchestrate.runlock import Holder, gone
    from caiman.track.query import experiment_runs, missing_history
    from caiman.track.store import check_reachable, store_line

    specs = selected_specs(experiment, profile, set_, task, method, seed)
    check_reachable()
    typer.echo(store_line(), err=True)
    frame = experiment_runs(specs[0].experiment)
    by_hash = {row.hash: row for row in frame.itertuples()}
    table = Table(title=f"{specs[0].experiment} (profile {specs[0].profile})")
    for col in ("task", "method", "seed", "hash", "status", "iteration", "last success", "duration"):
        table.add_column(col)
    counts: dict[str, int] = {}
    short: list[str] = []
    interrupted: list[str] = []
    for spec in specs:
        row = by_hash.get(spec.hash)
        if row is None:
            cells = ["MISSING", "-", "-", "-"]
        else:
            end = row.end_time if row.status != "RUNNING" and row.end_time else time.time() * 1000
            success = (
                "-"
                if row.last_success is None or row.last_success != row.last_success
                else f"{row.last_success:.3f}"
            )
            state = row.status
            holder = Holder.parse(row.holder)
            if state == "RUNNING" and holder is not None and gone(holder):
                state = "INTERRUPTED"  # its process on this machine is gone; the store was not told
                end = _mtime_ms(run_workdir(spec.hash, row.run_id) / CHECKPOINT)  # None: no checkpoint
                interrupted.append(f"  INTERRUPTED {spec.run_name} [{spec.hash}] run {row.run_id}")
            if state == "FINISHED":
                why = missing_history(row.run_id, spec.train.iterations, spec.train.eval_interval)
                if why is not None:
                    state = "INCOMPLETE"
                    short.append(f"  INCOMPLETE {spec.run_name} [{spec.hash}] run {row.run_id}: {why}")
            cells = [
                state,
                f"{row.iteration}/{spec.train.iterations}",
                success,
                "-" if end is None else _fmt_s((end - row.start_time) / 1000),
            ]
        counts[cells[0]] = counts.get(cells[0], 0) + 1
        table.add_row(spec.task.name, spec.variant, str(spec.seed), spec.hash, *cells)
    console.print(table)
    typer.echo(", ".join(f"{v} {k.lower()}" for k, v in sorted(counts.items())))
    if short:
        typer.echo(
            "runs marked FINISHED whose history is shorter than their spec (not counted by reports; "
            "delete them in MLflow and rerun the sweep):"
        )
        for line in short:
            typer.echo(line)
    if counts.get("KILLED"):
        typer.echo("KILLED: a stop signal ended the run (not a failure); the same sweep resumes it")
    if interrupted:
        typer.echo(
            "runs the store marks RUNNING whose training process on this machine is gone (killed with "
            "its session or machine; duration up to its last checkpoint): the same sweep resumes them"
        )
        for line in interrupted:
            typer.echo(line)


def _mtime_ms(path: Path) -> float | None:
    """When `path` was last written (ms since the epoch); None if it does not exist."""
    try:
        return path.stat().st_mtime * 1000
    except OSError:
        return None


def transfer(
    source: Annotated[
        str, typer.Option("--from", help="task whose registered residual (residual-<task>) is reused")
    ],
    target: Annotated[str, typer.Option("--to", help="the new task")] = "single_wall_random_target",
    profile: ProfileOpt = None,
    seeds: Annotated[
        str | None, typer.Option("--seeds", help="comma-separated seeds (default: the profile's)")
    ] = None,
    alias: Annotated[
        str | None,
        typer.Option(
            "--alias",
            help="model version: latest, seed<k> or run:<hash> (default: for single_wall -> "
            "single_wall_random_target paper-transfer's pin, else latest)",
        ),
    ] = None,
    scratch: Annotated[bool, typer.Option("--scratch/--no-scratch", help="also train from scratch")] = True,
    workers: Annotated[int, typer.Option("--workers", "-w", min=1)] = 1,
    retries: Annotated[int, typer.Option("--retries", min=0)] = 1,
    set_: SetOpt = None,
    gifs: Annotated[bool, typer.Option("--gifs/--no-gifs")] = True,
) -> None:
    """Train CAIMAN on TARGET with the residual initialised from `residual-<from>` (and from scratch)."""
    from caiman.orchestrate.execute import check_backends, check_workdir
    from caiman.orchestrate.live import LiveTable
    from caiman.orchestrate.sweep import run_local
    from caiman.orchestrate.transfer import residual_hint, transfer_specs
    from caiman.report.compare import arms, format_arms
    from caiman.track.models import resolve_residual
    from caiman.track.store import check_reachable

    seed_list = None
    if seeds:
        try:
            seed_list = [int(x) for x in seeds.split(",") if x.strip()]
        except ValueError:
            raise SpecError("--seeds", f"expected comma-separated integers, got {seeds!r}") from None
    specs = transfer_specs(
        State.catalog(), source, target, profile, seed_list, alias, scratch, parse_set_args(set_ or [])
    )
    check_backends(specs)
    check_reachable()
    check_workdir()
    for spec in {s.residual_alias: s for s in specs if s.residual_from}.values():
        hint = residual_hint(State.catalog(), spec)
        version, _ = resolve_residual(source, spec.residual_alias, producer_hint=hint)
        typer.echo(
            f"transfer {source} -> {target}: residual-{source} version {version} ({spec.residual_alias})"
        )
    with LiveTable(console, specs) as live:
        result = run_local(specs, workers=workers, retries=retries, gifs=gifs, on_update=live.update)
        live.update(result.states, force=True)
    counts = ", ".join(f"{v} {k.lower()}" for k, v in sorted(result.counts().items()))
    typer.echo(f"transfer {specs[0].experiment} [{specs[0].profile}]: {len(specs)} runs: {counts}")
    for line in format_arms(arms(specs)):  # the arms side by side, means over seeds
        typer.echo(f"  {line}")
    _exit_for(result, "transfer")


def restore_residuals(
    folder: Annotated[
        Path, typer.Argument(help="an exported report folder (reports/EXPERIMENT) or its residuals/")
    ],
) -> None:
    """Register the residual models an exported report carries (residuals/<hash>/model.pt) in the
    configured store, each as its run registered it: for transfer after the store was lost."""
    from caiman.report.residuals import MODEL_FILE, read_exported_residuals
    from caiman.track.models import has_residual, model_name, restore_residual
    from caiman.track.store import check_reachable, tracking_uri

    exported = read_exported_residuals(folder)  # every file checked before anything is written
    check_reachable()
    typer.echo(f"store: {tracking_uri()}", err=True)  # written to: created if missing
    restored = 0
    for res in exported:
        what = f"{model_name(res.task)} seed {res.seed} [{res.profile}] run:{res.hash}"
        if has_residual(res.task, res.hash):
            typer.echo(f"{what}: in the store already")
            continue
        version = restore_residual(
            res.folder / MODEL_FILE, res.task, res.seed, res.hash, res.profile, res.origin
        )
        restored += 1
        typer.echo(f"{what}: restored as version {version}")
    typer.echo(f"{restored} of {len(exported)} residuals restored from {folder}")
