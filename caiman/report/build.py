"""build_report: one experiment's figures, statistics and README; build_all: every paper experiment."""

from __future__ import annotations

import shlex
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.report.data import FINISHED, MISSING, Collected, collect, exported_only, from_store, relative
from caiman.report.drift import changed_runs, drift_notes
from caiman.report.export import read_histories, write_histories
from caiman.report.figures import cai_contact_figure, save, success_figure
from caiman.report.manifest import MANIFEST_FILE, Manifest, read_manifest, set_args, set_words, write_manifest
from caiman.report.residuals import export_residuals
from caiman.report.sources import HISTORIES_FILE, ReportSource, choose_source
from caiman.report.stats import BOOTSTRAP_REPS, mean_curves, summarise
from caiman.report.style import PAPER_EXPERIMENTS, reference_variant, styles, task_title
from caiman.report.write import missing_frame, readme_markdown, summary_markdown, write_csv
from caiman.spec import RunSpec

TRACE_FILE = "cai_contact_trace.npz"
CAI_FIGURE = "cai_contact.png"
SUCCESS_FIGURE = "success.png"


@dataclass
class ReportResult:
    """What a report wrote and found. `figure` is the success-rate Figure (Agg canvas, for inspection)."""

    experiment: str
    profile: str
    out: Path
    files: list[Path]
    expected: int
    finished: int
    missing: pd.DataFrame
    summary: pd.DataFrame
    aggregate: pd.DataFrame
    figure: Figure
    notes: list[str] = field(default_factory=list)
    cai_figure: Figure | None = None
    source: str = ""  # in words: the MLflow store or the exported histories it was built from

    @property
    def complete(self) -> bool:
        return self.finished == self.expected


def build_report(
    experiment: str,
    profile: str | None = None,
    out: Path | None = None,
    source: str | Path = "mlflow",
    *,
    render_tasks: bool = True,
    command: str | None = None,
    reps: int = BOOTSTRAP_REPS,
    catalog: Catalog | None = None,
    overrides: dict[str, Any] | None = None,
    keep_exported: bool | None = None,
) -> ReportResult:
    """Write success.png/.pdf, summary.csv/.md, aggregate.csv, missing.csv, histories.csv with its
    export.json (experiment, profile, overrides), README.md (plus tasks/<task>.png and cai_contact.png
    when available, and residuals/ for finished runs that registered a residual model) into `out`
    (default reports/<experiment>).

    `source`: "mlflow" (the configured store) or the path of an exported histories.csv. `profile`: None
    takes the experiment's default profile, or the profile its runs were made with if the default has none.
    Missing and unfinished runs are listed, never fatal.

    Built from the store over an out/histories.csv holding finished runs the store does not (a lost
    or fresh store): `keep_exported` True keeps those runs (from the export), False drops them, None
    refuses with a SpecError before anything is written. A finished run whose curve differs from the
    one out/histories.csv holds for its hash gets a note (caiman.report.drift).
    """
    out = Path(out) if out is not None else Path("reports") / Path(experiment).stem
    previous = out / HISTORIES_FILE
    keep = previous if from_store(source) and keep_exported and previous.is_file() else None
    collected = collect(
        experiment, profile, source, catalog, overrides, keep=keep
    )  # read first: `source` may be out/histories.csv
    if from_store(source) and keep_exported is None:
        refuse_loss(collected, previous)
    drift = []
    if from_store(source) and previous.is_file():  # read before it is written over
        changed = changed_runs(collected.histories, read_histories(previous), collected.experiment)
        drift = drift_notes(changed, relative(previous))
    out.mkdir(parents=True, exist_ok=True)
    notes = data_notes(collected) + manifest_notes(source, overrides or {}) + drift
    finished = collected.finished
    variants = list(
        dict.fromkeys(zip(collected.expected["variant"], collected.expected["label"], strict=True))
    )
    reference = reference_variant([v for v, _ in variants])
    tasks = list(dict.fromkeys(collected.expected["task"]))
    spans = collected.expected.groupby("task")["iterations"].max().to_dict()
    fig = success_figure(mean_curves(finished), tasks, styles(variants), spans)
    files = save(fig, out / SUCCESS_FIGURE)
    summary, aggregate = summarise(collected.expected, finished, reference, reps)
    files += [
        write_csv(summary, out / "summary.csv"),
        write_csv(aggregate, out / "aggregate.csv"),
        write_csv(missing_frame(collected), out / "missing.csv"),
        write_histories(collected.histories, out / "histories.csv"),
        write_manifest(
            Manifest(collected.experiment, collected.profile, dict(overrides or {})), out / "histories.csv"
        ),
    ]
    pictures = render_task_pictures(collected, out, notes) if render_tasks else {}
    files += [out / p for p in pictures.values()]
    files += carry_trace(source, out)
    files += export_residuals(collected, source, out)
    cai_fig = cai_contact_from_trace(out, notes)
    figures = {"Success rate": SUCCESS_FIGURE}
    if cai_fig is not None:
        figures["CAI reward vs contact"] = CAI_FIGURE
        files += [out / CAI_FIGURE, (out / CAI_FIGURE).with_suffix(".pdf")]
    command = command or default_command(experiment, collected.profile, out, source, overrides)
    (out / "summary.md").write_text(summary_markdown(collected, summary, aggregate, reference, notes))
    (out / "README.md").write_text(readme_markdown(collected, command, figures, pictures, notes))
    files += [out / "summary.md", out / "README.md"]
    return ReportResult(
        collected.experiment,
        collected.profile,
        out,
        files,
        len(collected.expected),
        int((collected.expected["status"] == FINISHED).sum()),
        missing_frame(collected),
        summary,
        aggregate,
        fig,
        notes,
        cai_fig,
        collected.source,
    )


def plan_all(out_root: Path) -> list[ReportSource]:
    """The source of each paper experiment's report in out_root/<name>: its runs in the store, else
    its committed histories.csv (with the overrides of its export.json), else none."""
    return [choose_source(name, Path(out_root) / name) for name in PAPER_EXPERIMENTS]


def build_all(
    out_root: Path,
    *,
    render_tasks: bool = True,
    command: str = "caiman report --all",
    catalog: Catalog | None = None,
    plan: list[ReportSource] | None = None,
    keep_exported: bool | None = None,
) -> list[ReportResult]:
    """A report in out_root/<name> for each of paper-fig4, paper-cart, paper-transfer, smoke that has
    runs in the store or a histories.csv in out_root/<name> (`plan`, default plan_all(out_root)).

    A report rebuilt from its export gets the full `caiman report ... --from-export ... --set ...`
    line as its command; one built from the store gets `command`. `keep_exported`: as in
    build_report, checked for every experiment before any is written."""
    results = []
    plan = plan_all(out_root) if plan is None else plan
    if keep_exported is None:
        refuse_losses([(src, Path(out_root) / src.experiment) for src in plan], catalog)
    for src in plan:
        if src.source is None:
            continue
        results.append(
            build_report(
                src.experiment,
                src.profile,
                Path(out_root) / src.experiment,
                src.source,
                render_tasks=render_tasks,
                command=command if src.source == "mlflow" else None,
                catalog=catalog,
                overrides=src.overrides,
                keep_exported=keep_exported,
            )
        )
    return results


def refuse_losses(reports: list[tuple[ReportSource, Path]], catalog: Catalog | None = None) -> None:
    """refuse_loss for each store-built report of `reports` (source, output folder), before any of
    them is written."""
    for src, out in reports:
        if src.source is not None and from_store(src.source):
            collected = collect(src.experiment, src.profile, src.source, catalog, src.overrides)
            refuse_loss(collected, Path(out) / HISTORIES_FILE)


def refuse_loss(collected: Collected, previous: Path) -> None:
    """SpecError when the export at `previous` holds finished runs that `collected` (built from the
    store) does not: writing the report over it would lose them."""
    if not previous.is_file():
        return
    frame = read_histories(previous)
    lost = exported_only(frame, collected.experiment, set(collected.expected["hash"]), collected.expected)
    if lost.empty:
        return
    shown = ", ".join(lost["hash"][:4]) + (", ..." if len(lost) > 4 else "")
    raise SpecError(
        str(previous),
        f"holds {len(lost)} finished run(s) of {collected.experiment} that the store does not ({shown}); "
        "a report from the store alone would drop them: --keep-exported keeps them, --drop-exported "
        "rebuilds from the store alone",
    )


# --------------------------------------------------------------------------- pieces


def data_notes(collected: Collected) -> list[str]:
    """What is missing or ignored, in words."""
    exp, notes = collected.expected, []
    if not (exp["status"] != MISSING).any():
        notes.append(f"no runs of {collected.experiment} (profile {collected.profile}) in {collected.source}")
    if len(collected.ignored):
        other = sorted({str(p) for p in collected.ignored["profile"].dropna()})
        notes.append(
            f"{len(collected.ignored)} run(s) in the source match no spec of profile {collected.profile} "
            f"(their profiles: {', '.join(other) or 'unknown'}; or older specs) and were ignored"
        )
    for spec_hash, why in collected.incomplete.items():
        notes.append(
            f"run {spec_hash} is FINISHED in the source but its history is short ({why}); "
            "not counted as finished"
        )
    unfinished = int((exp["status"] != FINISHED).sum())
    if unfinished:
        notes.append(f"{unfinished} of {len(exp)} expected runs are missing or unfinished (missing.csv)")
    done = exp[exp["status"] == FINISHED]
    for task in dict.fromkeys(exp["task"]):
        if not (done["task"] == task).any():
            notes.append(f"{task_title(task)}: no finished runs; its panel is empty")
            continue
        for label in dict.fromkeys(exp.loc[exp["task"] == task, "label"]):
            if not ((done["task"] == task) & (done["label"] == label)).any():
                notes.append(f"{task_title(task)} / {label}: no finished seeds; not drawn")
    return notes


def manifest_notes(source: str | Path, overrides: dict[str, Any]) -> list[str]:
    """A note when the export's export.json records overrides this build did not apply."""
    if from_store(source):
        return []
    manifest = read_manifest(Path(source))
    if manifest is None:
        return []
    left = {k: v for k, v in manifest.overrides.items() if overrides.get(k, object()) != v}
    if not left:
        return []
    return [
        f"{MANIFEST_FILE} beside the export records {set_args(left)} (the settings its runs were made "
        "with), not applied here: runs whose hashes depend on them match no spec"
    ]


def render_task_pictures(collected: Collected, out: Path, notes: list[str]) -> dict[str, str]:
    """tasks/<task>.png per task via caiman.sim.render.render_task; failures become notes."""
    try:
        from caiman.orchestrate.lowlevel_policy import lowlevel_policy_for
        from caiman.sim.render import render_task
    except Exception as exc:
        notes.append(f"task pictures skipped: caiman.sim.render.render_task unavailable ({_why(exc)})")
        return {}
    first: dict[str, RunSpec] = {}
    for s in collected.specs:
        first.setdefault(s.task.name, s)
    pictures: dict[str, str] = {}
    for spec in first.values():
        rel = f"tasks/{spec.task.name}.png"
        try:
            (out / "tasks").mkdir(parents=True, exist_ok=True)
            render_task(spec.task, out / rel, lowlevel_policy=lowlevel_policy_for(spec.task))
        except Exception as exc:
            notes.append(f"task picture {spec.task.name} skipped ({_why(exc)})")
            continue
        if (out / rel).is_file():
            pictures[spec.task.name] = rel
        else:
            notes.append(f"task picture {spec.task.name} skipped (render_task wrote no file)")
    return pictures


def carry_trace(source: str | Path, out: Path) -> list[Path]:
    """Copy the CAI trace beside an exported histories.csv into `out` (when `out` has none), so a
    report rebuilt in another folder keeps its CAI-vs-contact figure. Returns what it wrote."""
    if from_store(source):
        return []
    beside, target = Path(source).parent / TRACE_FILE, out / TRACE_FILE
    if not beside.is_file() or target.exists():
        return []
    shutil.copyfile(beside, target)
    return [target]


def cai_contact_from_trace(out: Path, notes: list[str]) -> Figure | None:
    """cai_contact.png from out/cai_contact_trace.npz (keys cai, contact, optional frames), if present."""
    path = out / TRACE_FILE
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as npz:
            trace = {k: npz[k] for k in npz.files}
        frames = list(trace.pop("frames")) if "frames" in trace else None
        return cai_contact_figure(trace, frames, out / CAI_FIGURE)
    except Exception as exc:
        notes.append(f"CAI-vs-contact figure skipped: {TRACE_FILE} unreadable ({_why(exc)})")
        return None


def default_command(
    experiment: str, profile: str, out: Path, source: str | Path, overrides: dict[str, Any] | None = None
) -> str:
    """The `caiman report` command line that rebuilds this report."""
    args = ["caiman", "report", experiment, "--profile", profile, "--out", _shown(out)]
    if not from_store(source):
        args += ["--from-export", _shown(Path(source))]
    return shlex.join(args + set_words(overrides or {}))


def _shown(path: Path) -> str:
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _why(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:200]}" if text else type(exc).__name__
