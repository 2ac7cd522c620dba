"""The `caiman` command line: parse, call, print. Bad input is one line on stderr and exit code 2."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from caiman import __version__, help_format  # noqa: F401 (importing it shows flags without <bool>)
from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import expand, select
from caiman.overrides import parse_set_args

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    invoke_without_command=True,  # `caiman --version` alone reaches root(); anything else needs a command
    pretty_exceptions_enable=False,
    help="Causal action influence for whole-body object pushing, on MuJoCo.",
)
console = Console(width=None if sys.stdout.isatty() else 160)

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="dotted override, e.g. train.num_envs=64 or method.sigma=0.05 (repeatable)"),
]
ProfileOpt = Annotated[
    str | None, typer.Option("--profile", "-p", help="budget profile (default: the experiment's)")
]
TaskOpt = Annotated[list[str] | None, typer.Option("--task", help="only these tasks (repeatable)")]
MethodOpt = Annotated[
    list[str] | None, typer.Option("--method", help="only these methods / variants (repeatable)")
]
SeedOpt = Annotated[list[int] | None, typer.Option("--seed", help="only these seeds (repeatable)")]


class State:
    registry: list[Path] = []

    @classmethod
    def catalog(cls) -> Catalog:
        return Catalog.from_env(cls.registry)


@app.callback()
def root(
    ctx: typer.Context,
    version: Annotated[bool, typer.Option("--version", help="print the version and exit")] = False,
    registry: Annotated[
        list[Path] | None,
        typer.Option(
            "--registry", help="a folder of your own tasks/, methods/, profiles/, experiments/ (repeatable)"
        ),
    ] = None,
) -> None:
    """caiman: sweeps of CAIMAN and its baselines, tracked in MLflow."""
    # not an eager callback: click checks the command name first, so `--version true` is an error
    if version:
        typer.echo(f"caiman {__version__}")
        raise typer.Exit()
    if ctx.invoked_subcommand is None:
        ctx.fail("Missing command.")
    State.registry = list(registry or [])


@app.command("list")
def list_cmd() -> None:
    """Tasks, methods, profiles and experiments in the catalog, one line each."""
    cat = State.catalog()
    for kind, label in (
        ("tasks", "task"),
        ("methods", "method"),
        ("profiles", "profile"),
        ("experiments", "experiment"),
    ):
        for name in cat.names(kind):
            spec = cat.load(kind, name)
            typer.echo(f"{label:<11}{name:<28}{getattr(spec, 'description', '')}")


@app.command()
def show(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    set_: SetOpt = None,
    task: TaskOpt = None,
    method: MethodOpt = None,
    seed: SeedOpt = None,
) -> None:
    """The expanded run table of an experiment: task, method, seed, iterations, num_envs, hash."""
    runs = select(
        expand(State.catalog(), experiment, profile, parse_set_args(set_ or [])), task, method, seed
    )
    table = Table(title=f"{runs[0].experiment} (profile {runs[0].profile}): {len(runs)} runs")
    for col in ("#", "task", "method", "seed", "iterations", "num_envs", "hash"):
        table.add_column(col, justify="right" if col in ("#", "seed", "iterations", "num_envs") else "left")
    for i, run in enumerate(runs):
        table.add_row(
            str(i),
            run.task.name,
            run.variant,
            str(run.seed),
            str(run.train.iterations),
            str(run.train.num_envs),
            run.hash,
        )
    console.print(table)


def _fmt_s(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


@app.command()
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

    from caiman.orchestrate.execute import LAST_SUCCESS_KEY, check_workdir, execute
    from caiman.orchestrate.expand import resolve_single
    from caiman.track.store import check_reachable

    spec = resolve_single(State.catalog(), task, method, seed, profile, parse_set_args(set_ or []))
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
    if outcome.status == "FAILED":
        typer.echo(f"run {spec.hash} FAILED: {outcome.error}", err=True)
        raise typer.Exit(1)
    success = "-" if outcome.final_success is None else f"{outcome.final_success:.3f}"
    typer.echo(
        f"{outcome.status} {spec.run_name} hash={spec.hash} run_id={outcome.run_id} final_success={success}"
    )


@app.command()
def sweep(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    workers: Annotated[int, typer.Option("--workers", "-w", min=1, help="runs in parallel")] = 1,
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
) -> None:
    """Run every RunSpec of an experiment: finished ones are skipped, unfinished ones resumed."""
    from caiman.orchestrate.execute import check_workdir
    from caiman.orchestrate.sweep import run_local
    from caiman.track.store import check_reachable, ensure_experiment

    if executor not in ("local", "ray"):
        raise SpecError("--executor", f"unknown executor {executor!r}; allowed: local, ray")
    specs = select(
        expand(State.catalog(), experiment, profile, parse_set_args(set_ or [])), task, method, seed
    )
    check_reachable()
    check_workdir()
    # created here, from the catalog this command sees (--registry too), with the YAML's description
    ensure_experiment(specs[0].experiment, State.catalog().experiment(experiment).description or "")
    got: list[int] = []

    def on_term(signum, frame):
        got.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        if executor == "ray":
            from caiman.orchestrate.ray_executor import run_ray

            result = run_ray(specs, address=address, workers=workers, retries=retries, gifs=gifs)
        else:
            from caiman.orchestrate.live import LiveTable

            with LiveTable(console, specs) as live:
                result = run_local(specs, workers=workers, retries=retries, gifs=gifs, on_update=live.update)
                live.update(result.states, force=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
    counts = ", ".join(f"{v} {k.lower()}" for k, v in sorted(result.counts().items()))
    typer.echo(f"sweep {specs[0].experiment} [{specs[0].profile}]: {len(specs)} runs: {counts}")
    if result.interrupted:
        name = "SIGTERM" if got else "SIGINT"
        typer.echo(
            f"sweep interrupted by {name}: unfinished runs resume from their last checkpoint when the "
            "same command runs again",
            err=True,
        )
        raise typer.Exit(143 if got else 130)
    for st in result.failed:
        typer.echo(f"  FAILED {st.spec.run_name} [{st.spec.hash}]: {st.error}", err=True)
    if result.failed:
        raise typer.Exit(1)


@app.command()
def status(
    experiment: Annotated[str, typer.Argument(help="experiment name or path to an experiment YAML")],
    profile: ProfileOpt = None,
    set_: SetOpt = None,
    task: TaskOpt = None,
    method: MethodOpt = None,
    seed: SeedOpt = None,
) -> None:
    """The run table from MLflow: hash, status, iteration reached, last eval success, duration; missing runs too."""
    from caiman.track.query import experiment_runs, missing_history
    from caiman.track.store import check_reachable, store_line

    specs = select(
        expand(State.catalog(), experiment, profile, parse_set_args(set_ or [])), task, method, seed
    )
    check_reachable()
    typer.echo(store_line(), err=True)
    frame = experiment_runs(specs[0].experiment)
    by_hash = {row.hash: row for row in frame.itertuples()}
    table = Table(title=f"{specs[0].experiment} (profile {specs[0].profile})")
    for col in ("task", "method", "seed", "hash", "status", "iteration", "last success", "duration"):
        table.add_column(col)
    counts: dict[str, int] = {}
    short: list[str] = []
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
            if state == "FINISHED":
                why = missing_history(row.run_id, spec.train.iterations, spec.train.eval_interval)
                if why is not None:
                    state = "INCOMPLETE"
                    short.append(f"  INCOMPLETE {spec.run_name} [{spec.hash}] run {row.run_id}: {why}")
            cells = [
                state,
                f"{row.iteration}/{spec.train.iterations}",
                success,
                _fmt_s((end - row.start_time) / 1000),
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


@app.command()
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
    from caiman.orchestrate.compare import arms, format_arms
    from caiman.orchestrate.execute import check_workdir
    from caiman.orchestrate.live import LiveTable
    from caiman.orchestrate.sweep import run_local
    from caiman.orchestrate.transfer import residual_hint, transfer_specs
    from caiman.track.registry import resolve_residual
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
    if result.failed:
        raise typer.Exit(1)


@app.command()
def ui(
    port: Annotated[int, typer.Option("--port", help="port of the MLflow UI")] = 5000,
    host: Annotated[
        str, typer.Option("--host", help="bind address (loopback unless you mean it)")
    ] = "127.0.0.1",
) -> None:
    """The MLflow UI on the configured store, bound to 127.0.0.1 by default. This process becomes the
    MLflow server (exec): SIGTERM or Ctrl-C stops it and its workers, nothing is left behind."""
    from caiman.track.store import artifact_root, tracking_uri

    uri = tracking_uri()
    if uri.startswith(("http://", "https://")):
        typer.echo(f"the store is a server already: open {uri}")
        return
    cmd = [
        sys.executable,
        "-m",
        "mlflow",
        "server",
        "--backend-store-uri",
        uri,
        "--host",
        host,
        "--port",
        str(port),
    ]
    root = artifact_root()
    if root:
        cmd += ["--default-artifact-root", root]
    typer.echo(
        f"MLflow UI on http://{host}:{port}/#/experiments?workflowType=machine_learning "
        f"(the Model training view; store {uri}); Ctrl-C stops it"
    )
    # MLflow 3.18's background job workers make the server start 3x slower; the UI does not use them.
    env = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false", **os.environ}
    sys.stdout.flush()
    sys.stderr.flush()
    # exec, not a child: a signal to this pid reaches `mlflow server`, which forwards it to uvicorn
    os.execve(sys.executable, cmd, env)


def _record_trace(experiment: str, out: Path) -> None:
    """The CAI-vs-contact trace from the experiment's first finished CAIMAN single_object run, if any."""
    from caiman.report.trace import find_caiman_run, record_cai_trace

    run_id = find_caiman_run(experiment)
    if run_id is not None:
        record_cai_trace(run_id, out)


@app.command()
def report(
    experiment: Annotated[str | None, typer.Argument(help="experiment name (omit with --all)")] = None,
    profile: ProfileOpt = None,
    out: Annotated[Path | None, typer.Option("--out", help="folder (default: reports/EXPERIMENT)")] = None,
    from_export: Annotated[
        Path | None,
        typer.Option("--from-export", help="build from an exported histories.csv instead of MLflow"),
    ] = None,
    all_: Annotated[bool, typer.Option("--all", help="every paper experiment present in the store")] = False,
    set_: SetOpt = None,
) -> None:
    """Figures, summary.csv/md and a README from the MLflow store, or from the committed
    reports/EXPERIMENT/histories.csv (with the --set overrides of its export.json) when the store holds
    no runs of the experiment."""
    import shlex

    from caiman.report import build_all, build_report
    from caiman.report.build import plan_all
    from caiman.report.sources import ReportSource, choose_source
    from caiman.track.store import check_reachable, store_line, tracking_uri

    command = shlex.join(["caiman", *sys.argv[1:]])
    if all_:
        if set_:
            raise SpecError("--set", "applies to one experiment's report, not to --all")
        check_reachable()
        typer.echo(store_line(), err=True)
        for name in ("paper-fig4", "smoke"):
            _record_trace(name, Path("reports") / name)
        plan = plan_all(Path("reports"))
        for src in plan:
            typer.echo(f"{src.experiment}: {src.describe(tracking_uri())}")
        if all(src.source is None for src in plan):
            names = ", ".join(src.experiment for src in plan)
            raise SpecError(
                "report --all",
                f"no runs of {names} in {tracking_uri()} and no reports/<experiment>/histories.csv to "
                "rebuild from: run a sweep first (caiman sweep smoke)",
            )
        results = build_all(Path("reports"), command=command, catalog=State.catalog(), plan=plan)
    else:
        if experiment is None:
            raise SpecError("EXPERIMENT", "name an experiment, or pass --all")
        overrides = parse_set_args(set_ or [])
        if from_export is not None and not from_export.is_file():
            raise SpecError("--from-export", f"no such file: {from_export}")
        State.catalog().experiment(experiment)  # unknown names fail here, before anything is written
        folder = out or Path("reports") / Path(experiment).stem
        if from_export is None:
            check_reachable()
            typer.echo(store_line(), err=True)
            src = choose_source(experiment, folder, overrides)
            if src.source is None:  # neither: an empty report from the store that says so
                src = ReportSource(experiment, "mlflow", None, overrides)
            typer.echo(f"{experiment}: {src.describe(tracking_uri())}")
            if src.source == "mlflow":
                _record_trace(experiment, folder)
        else:
            src = ReportSource(experiment, from_export, None, overrides)
        results = [
            build_report(
                experiment,
                profile or src.profile,
                out,
                source=src.source,
                command=command if src.source == "mlflow" or from_export is not None else None,
                catalog=State.catalog(),
                overrides=src.overrides,
            )
        ]
    for res in results:
        typer.echo(
            f"{res.experiment} [{res.profile}]: {res.finished}/{res.expected} runs finished -> {res.out}"
        )
        for note in res.notes:
            typer.echo(f"  note: {note}")


@app.command()
def tune(
    experiment: Annotated[str, typer.Argument(help="experiment whose runs the trials train")],
    space: Annotated[
        Path, typer.Option("--space", help="search-space YAML (dotted spec paths -> distributions)")
    ],
    trials: Annotated[int, typer.Option("--trials", help="trials in total (a rerun continues toward it)")],
    workers: Annotated[int, typer.Option("--workers", "-w", help="parallel worker processes")] = 1,
    study: Annotated[
        str | None, typer.Option("--study", help="study name (default EXPERIMENT-PROFILE-tune)")
    ] = None,
    storage: Annotated[
        str | None,
        typer.Option("--storage", help="Optuna RDB URL or journal file (default .caiman/tune/STUDY.journal)"),
    ] = None,
    profile: ProfileOpt = None,
    set_: SetOpt = None,
) -> None:
    """Optuna search over spec fields; objective: mean AUC of eval success; best params as a YAML overlay."""
    from caiman.track.store import check_reachable
    from caiman.tune import tune as run_tune

    if not space.is_file():
        raise SpecError("--space", f"no such file: {space}")
    check_reachable()
    run_tune(
        experiment,
        space,
        trials,
        workers=workers,
        study=study,
        storage=storage,
        profile=profile,
        cli_sets=parse_set_args(set_ or []),
        catalog=State.catalog(),
        echo=typer.echo,
    )


bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks: ratios measured side by side in one run.")
app.add_typer(bench_app, name="bench")


def _int_list(text: str, flag: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise SpecError(flag, f"expected comma-separated positive integers, got {text!r}") from None
    if not values or min(values) <= 0:
        raise SpecError(flag, f"expected comma-separated positive integers, got {text!r}")
    return values


@bench_app.command("env")
def bench_env_cmd(
    num_envs: Annotated[str, typer.Option("--num-envs", help="comma-separated env counts")] = "64,256,1024",
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    task: Annotated[str, typer.Option("--task")] = "single_object",
) -> None:
    """HL steps/s of the env, of raw batched physics and of a naive per-env loop; their ratios."""
    import json

    from caiman.sim.bench import bench_env, format_bench

    result = bench_env(_int_list(num_envs, "--num-envs"), task=State.catalog().task(task))
    typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench(result))


@bench_app.command("robot")
def bench_robot_cmd(
    num_envs: Annotated[str, typer.Option("--num-envs", help="comma-separated env counts")] = "16,64",
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    task: Annotated[str, typer.Option("--task")] = "single_object",
) -> None:
    """HL steps/s of a task with the Go2 (its LL policy at 50 Hz) and with the planar base; their ratio."""
    import json

    from caiman.lowlevel.policy import load_lowlevel_policy
    from caiman.sim.bench_robot import bench_robot, format_bench_robot

    counts = _int_list(num_envs, "--num-envs")
    spec = State.catalog().task(task)
    _, _, source = load_lowlevel_policy()  # a missing policy: one line naming `caiman lowlevel train`
    result = bench_robot(counts, spec)
    typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench_robot(result, source))


@bench_app.command("train")
def bench_train_cmd(
    num_envs: Annotated[str, typer.Option("--num-envs", help="comma-separated env counts")] = "128,1024,4096",
    iterations: Annotated[int, typer.Option("--iterations", min=1, help="timed iterations")] = 3,
    warmup: Annotated[int, typer.Option("--warmup", min=0, help="untimed iterations first")] = 2,
    task: Annotated[str, typer.Option("--task")] = "single_wall",
    method: Annotated[str, typer.Option("--method")] = "caiman",
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    set_: SetOpt = None,
) -> None:
    """Seconds per training iteration of the paper profile (evaluation amortised at its schedule) and
    the share of each phase: physics, policy, CAI, observations/rewards, dynamics, PPO, evaluation."""
    import json

    from caiman.learn.bench import bench_train, format_bench_train

    State.catalog().task(task), State.catalog().method(method)  # unknown names: one line
    result = bench_train(
        _int_list(num_envs, "--num-envs"),
        iterations=iterations,
        warmup=warmup,
        task=task,
        method=method,
        sets=parse_set_args(set_ or []),
    )
    typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench_train(result))


@bench_app.command("cai")
def bench_cai_cmd(
    num_envs: Annotated[int, typer.Option("--num-envs", min=1)] = 256,
    iterations: Annotated[int, typer.Option("--iterations", min=1)] = 6,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
) -> None:
    """The share of one training iteration spent on CAI (estimate + dynamics training); target <= 0.25."""
    import json

    from caiman.learn.bench import bench_cai

    result = bench_cai(num_envs=num_envs, iterations=iterations)
    if as_json:
        typer.echo(json.dumps(result, sort_keys=True))
    else:
        typer.echo(
            f"num_envs={result['num_envs']}: cai_share={result['cai_share']:.3f} "
            f"(CAI estimate {result['cai_estimate_s'] * 1e3:.1f} ms + dynamics training "
            f"{result['dynamics_train_s'] * 1e3:.1f} ms of {result['iteration_s'] * 1e3:.0f} ms per iteration, "
            f"median of {result['iterations']})"
        )


probe_app = typer.Typer(no_args_is_help=True, help="Method-agnostic probes: no learning, scripted policies.")
app.add_typer(probe_app, name="probe")


@probe_app.command("task")
def probe_task_cmd(
    task: Annotated[str, typer.Argument(help="task name")],
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    rel_error: Annotated[
        float, typer.Option("--rel-error", min=0.001, max=1.0, help="target relative standard error")
    ] = 0.1,
    batch: Annotated[int, typer.Option("--batch", min=1, help="episodes per batch (parallel envs)")] = 256,
    max_episodes: Annotated[
        int, typer.Option("--max-episodes", min=1, help="episodes at most per estimate")
    ] = 65536,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="task override, e.g. task.success_threshold=0.5")
    ] = None,
) -> None:
    """The scripted pusher's success, the wall-blind pusher's and the random-direction pusher's
    discovery rate (share of steps at the target) on TASK; keys scripted_success, discovery_rate."""
    import json

    from caiman.overrides import apply, split_by_section
    from caiman.sim.probe import format_probe, probe_task

    parts = split_by_section(parse_set_args(set_ or []), "--set")
    if parts["method"] or parts["train"]:
        raise SpecError("--set", "a task probe takes task.* overrides only (no method or training)")
    spec = apply(State.catalog().task(task), parts["task"], "--set", "task")
    result = probe_task(spec, rel_error=rel_error, batch=batch, max_episodes=max_episodes, seed=seed)
    typer.echo(json.dumps(result.as_dict(), sort_keys=True) if as_json else format_probe(result))


@app.command()
def render(
    task: Annotated[str, typer.Argument(help="task name")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write")],
) -> None:
    """A picture of a task's scene (offscreen, like the paper's task figure)."""
    from caiman.sim.render import render_task

    spec = State.catalog().task(task)
    if out.suffix.lower() != ".png":
        raise SpecError("--out", f"expected a .png file, got {out}")
    render_task(spec, out)
    typer.echo(f"wrote {out}")


@app.command()
def play(
    run_ref: Annotated[
        str, typer.Argument(metavar="RUN", help="spec hash, MLflow run id, or models:/NAME/VERSION")
    ],
    out: Annotated[Path, typer.Option("--out", help="GIF file to write")],
    iteration: Annotated[
        int | None, typer.Option("--iteration", help="the policy's iteration (only the final one is stored)")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="episode seed")] = 0,
) -> None:
    """One episode of a run's final policy on its task, as a GIF with iteration, success and contact."""
    from caiman.play import play as run_play
    from caiman.track.store import check_reachable, store_line

    check_reachable()
    res = run_play(run_ref, out, iteration, seed)
    typer.echo(store_line(), err=True)  # after: a bad RUN stays one line on stderr
    success = "-" if res.success is None else f"{res.success:.3f}"
    typer.echo(
        f"wrote {res.out}: {res.frames} frames, {res.run_name} (run {res.run_id}) at iteration "
        f"{res.iteration}, eval success {success}; this episode: contact in {res.contact_steps} steps, "
        f"{'at' if res.reached else 'not at'} the target at the end"
    )


lowlevel_app = typer.Typer(no_args_is_help=True, help="The legged low level: a velocity-tracking policy.")
app.add_typer(lowlevel_app, name="lowlevel")
RobotOpt = Annotated[str, typer.Option("--robot", help="robot with a spec in registry/lowlevel/")]
LLProfileOpt = Annotated[
    str,
    typer.Option(
        "--profile",
        "-p",
        help="profile the policy was trained at (other than default: lowlevel-ROBOT-PROFILE)",
    ),
]


@lowlevel_app.command("train")
def lowlevel_train(
    robot: RobotOpt = "go2",
    profile: Annotated[str | None, typer.Option("--profile", "-p", help="a profile of the spec file")] = None,
    set_: SetOpt = None,
    threads: Annotated[int, typer.Option("--threads", min=1, help="physics/torch threads")] = 1,
) -> None:
    """Train (or resume) the LL policy with rsl-rl PPO, tracked in MLflow, registered as lowlevel-ROBOT
    (another profile than default: lowlevel-ROBOT-PROFILE, which a Go2 run never picks up)."""
    from caiman.lowlevel.spec import load_lowlevel
    from caiman.lowlevel.train import MlflowLowLevelSink, default_workdir, train_lowlevel
    from caiman.track.store import check_reachable

    spec = load_lowlevel(robot, profile, parse_set_args(set_ or []))
    check_reachable()
    sink = MlflowLowLevelSink.open(spec)
    started = time.time()

    def progress(it: int, metrics: dict[str, float]) -> None:
        if it % 10 == 0 or it == spec.train.iterations:
            shown = {
                k: v for k, v in metrics.items() if k.startswith(("tracking/", "episode/", "reward/total"))
            }
            body = "  ".join(f"{k} {v:.3g}" for k, v in sorted(shown.items())[:6])
            typer.echo(f"{it}/{spec.train.iterations}  {body}  [{_fmt_s(time.time() - started)}]")

    try:
        result = train_lowlevel(spec, default_workdir(spec), sink=sink, progress=progress, nthread=threads)
    except KeyboardInterrupt:
        sink.fail("interrupted")
        raise
    except Exception as exc:
        sink.fail(f"{type(exc).__name__}: {exc}")
        raise
    line = f"FINISHED {spec.model_name} hash={spec.hash} run_id={sink.run_id} in {_fmt_s(result.wall_s)}"
    if result.evaluation is not None:
        ev = result.evaluation
        line += "  rms " + " ".join(f"{k}={v:.3f}" for k, v in ev.rms.items()) + f"  falls {ev.fall_rate:.3f}"
    typer.echo(line)


@lowlevel_app.command("eval")
def lowlevel_eval(
    robot: RobotOpt = "go2",
    alias: Annotated[str, typer.Option("--alias", help="registered version: latest or seed<k>")] = "latest",
    profile: LLProfileOpt = "default",
    policy: Annotated[Path | None, typer.Option("--policy", help="a TorchScript file instead")] = None,
    episodes: Annotated[int, typer.Option("--episodes", min=1, help="20 s episodes")] = 256,
    seconds: Annotated[float, typer.Option("--seconds", help="episode length (s)")] = 20.0,
    seed: Annotated[int, typer.Option("--seed", help="command sampling seed")] = 0,
    threads: Annotated[int, typer.Option("--threads", min=1)] = 1,
) -> None:
    """Tracking error RMS per command axis over random commands, and the fall rate, on flat ground."""
    from caiman.lowlevel.evaluate import evaluate_lowlevel
    from caiman.lowlevel.policy import registered_spec, spec_beside
    from caiman.lowlevel.spec import load_lowlevel, lowlevel_model_name
    from caiman.lowlevel.train import resolve_lowlevel

    load_lowlevel(robot, profile)  # an unknown robot or profile: one line naming the known ones
    if policy is None:
        version, policy = resolve_lowlevel(robot, alias, profile)
        name = lowlevel_model_name(robot, profile)
        source = f"{name} version {version}"
        spec = registered_spec(name, version, policy)  # the spec it was trained with
    elif not policy.is_file():
        raise SpecError("--policy", f"no such file: {policy}")
    else:
        source = str(policy)
        spec = spec_beside(policy, robot)
    ev = evaluate_lowlevel(policy, spec, episodes, seconds, seed=seed, nthread=threads)
    typer.echo(f"{source}: {episodes} episodes of {seconds:g} s, fall rate {ev.fall_rate:.3f}")
    for axis in ev.rms:
        typer.echo(f"  {axis}: tracking RMS {ev.rms[axis]:.3f} (standing still: {ev.command_rms[axis]:.3f})")


@lowlevel_app.command("report")
def lowlevel_report(
    robot: RobotOpt = "go2",
    alias: Annotated[str, typer.Option("--alias", help="registered version: latest or seed<k>")] = "latest",
    profile: LLProfileOpt = "default",
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="folder (default: reports/lowlevel-ROBOT, other profiles reports/lowlevel-ROBOT-PROFILE)",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option("--force", help="replace a report in --out of another profile or of a better policy"),
    ] = False,
    episodes: Annotated[int, typer.Option("--episodes", min=1, help="evaluation episodes")] = 256,
    seconds: Annotated[float, typer.Option("--seconds", help="episode length (s)")] = 20.0,
    seed: Annotated[int, typer.Option("--seed", help="command sampling seed")] = 0,
    threads: Annotated[int, typer.Option("--threads", min=1)] = 1,
) -> None:
    """The registered policy, its training curves and a fresh evaluation against the targets, as a
    committable folder (policy.pt, spec.json, history.csv, eval.json, curves.png, README.md)."""
    from caiman.lowlevel.report import write_lowlevel_report
    from caiman.lowlevel.spec import load_lowlevel

    load_lowlevel(robot, profile)
    readme = write_lowlevel_report(
        robot, out, alias, episodes, seconds, seed, threads, profile=profile, force=force
    )
    typer.echo(
        f"wrote {readme.parent}/ (README.md, policy.pt, spec.json, history.csv, eval.json, curves.png)"
    )


def main() -> None:
    """Entry point: one line and exit 2 for bad input, never a traceback for it."""
    try:
        rv = app(standalone_mode=False)
    except SpecError as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except typer.TyperException as err:  # usage errors: unknown option, missing argument, bad value
        message = err.format_message() if hasattr(err, "format_message") else str(err)
        typer.echo(f"error: {message}", err=True)
        sys.exit(2)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
