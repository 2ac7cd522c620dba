"""`caiman ui`, `report`, `render`, `play` and `plot`: looking at the store, a scene and runs."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from caiman.cli.common import State
from caiman.cli.options import ProfileOpt, SetOpt
from caiman.errors import SpecError
from caiman.overrides import parse_set_args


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
    keep_exported: Annotated[
        bool | None,
        typer.Option(
            "--keep-exported/--drop-exported",
            help="from the store over an export holding finished runs the store lacks: keep them from "
            "the export, or drop them (default: refuse)",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Figures, summary.csv/md and a README from the MLflow store, or from the committed
    reports/EXPERIMENT/histories.csv (with the --set overrides of its export.json) when the store holds
    no runs of the experiment."""
    import shlex

    from caiman.report import build_all, build_report
    from caiman.report.build import plan_all, refuse_losses
    from caiman.report.sources import ReportSource, choose_source
    from caiman.track.store import check_reachable, store_line, tracking_uri

    command = shlex.join(["caiman", *sys.argv[1:]])
    if all_:
        if set_:
            raise SpecError("--set", "applies to one experiment's report, not to --all")
        check_reachable()
        typer.echo(store_line(), err=True)
        plan = plan_all(Path("reports"))
        if keep_exported is None:  # before the traces: a refused report writes nothing
            refuse_losses([(src, Path("reports") / src.experiment) for src in plan], State.catalog())
            keep_exported = False  # checked: nothing to drop (finished runs never leave a store)
        for name in ("paper-fig4", "smoke"):
            _record_trace(name, Path("reports") / name)
        for src in plan:
            typer.echo(f"{src.experiment}: {src.describe(tracking_uri())}")
        if all(src.source is None for src in plan):
            names = ", ".join(src.experiment for src in plan)
            raise SpecError(
                "report --all",
                f"no runs of {names} in {tracking_uri()} and no reports/<experiment>/histories.csv to "
                "rebuild from: run a sweep first (caiman sweep smoke)",
            )
        results = build_all(
            Path("reports"), command=command, catalog=State.catalog(), plan=plan, keep_exported=keep_exported
        )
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
            if src.source == "mlflow" and keep_exported is None:
                refuse_losses([(src, folder)], State.catalog())
                keep_exported = False  # checked: nothing to drop (finished runs never leave a store)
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
                keep_exported=keep_exported,
            )
        ]
    for res in results:
        typer.echo(
            f"{res.experiment} [{res.profile}]: {res.finished}/{res.expected} runs finished -> {res.out}"
        )
        for note in res.notes:
            typer.echo(f"  note: {note}")


def render(
    task: Annotated[str, typer.Argument(help="task name")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write")],
) -> None:
    """A picture of a task's scene (offscreen, like the paper's task figure)."""
    from caiman.orchestrate.lowlevel_policy import lowlevel_policy_for
    from caiman.sim.render import render_task

    spec = State.catalog().task(task)
    if out.suffix.lower() != ".png":
        raise SpecError("--out", f"expected a .png file, got {out}")
    render_task(spec, out, lowlevel_policy=lowlevel_policy_for(spec))
    typer.echo(f"wrote {out}")


def play(
    run_ref: Annotated[
        str, typer.Argument(metavar="RUN", help="spec hash, MLflow run id, or models:/NAME/VERSION")
    ],
    out: Annotated[
        Path, typer.Option("--out", help="a .gif (every HL step) or .png (a strip of --frames) to write")
    ],
    iteration: Annotated[
        int | None, typer.Option("--iteration", help="the policy's iteration (only the final one is stored)")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="episode seed")] = 0,
    camera: Annotated[
        str, typer.Option("--camera", help="scene: the whole task; follow: aimed between robot and object")
    ] = "scene",
    frames: Annotated[
        str | None,
        typer.Option(
            "--frames", help="a .png strip's frame numbers, e.g. 0,25,50,99 (default: 5 evenly spaced)"
        ),
    ] = None,
) -> None:
    """One episode of a run's final policy on its task, as a GIF (or a PNG strip of a few frames) with
    iteration, success and contact."""
    from caiman.play import play as run_play
    from caiman.track.store import check_reachable, store_line

    picked = None if frames is None else _frame_numbers(frames)
    check_reachable()
    res = run_play(run_ref, out, iteration, seed, camera=camera, frame_numbers=picked)
    typer.echo(store_line(), err=True)  # after: a bad RUN stays one line on stderr
    success = "-" if res.success is None else f"{res.success:.3f}"
    typer.echo(
        f"wrote {res.out}: {res.frames} frames, {res.run_name} (run {res.run_id}) at iteration "
        f"{res.iteration}, eval success {success}; this episode: contact in {res.contact_steps} steps, "
        f"{'at' if res.reached else 'not at'} the target at the end"
    )


def _frame_numbers(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise SpecError("--frames", f"expected comma-separated frame numbers >= 0, got {text!r}") from None
    if not values or min(values) < 0:
        raise SpecError("--frames", f"expected comma-separated frame numbers >= 0, got {text!r}")
    return values


def plot(
    run_refs: Annotated[
        list[str],
        typer.Argument(metavar="RUN...", help="spec hashes, MLflow run ids or models:/NAME/VERSION"),
    ],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write")],
    metric: Annotated[
        list[str] | None,
        typer.Option(
            "--metric",
            help="a metric key, repeatable (default: eval/success_rate, and cai/mean where logged)",
        ),
    ] = None,
    smooth: Annotated[int, typer.Option("--smooth", help="trailing mean over this many iterations")] = 1,
) -> None:
    """A few runs' metric histories side by side, one panel per metric, as one PNG."""
    from caiman.report.plot import plot_runs
    from caiman.track.store import check_reachable, store_line

    check_reachable()
    runs = plot_runs(run_refs, metric or [], out, smooth)
    typer.echo(store_line(), err=True)
    for r in runs:
        points = ", ".join(f"{m} {n} points" for m, n in r.points.items())
        typer.echo(f"{r.label} (run {r.run_id}): {points}")
    typer.echo(f"wrote {out}")
