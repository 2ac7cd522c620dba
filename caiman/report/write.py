"""Report files: summary/aggregate/missing CSVs with fixed decimals, summary.md and README.md."""

from __future__ import annotations

import math
from decimal import ROUND_HALF_UP, Context, Decimal
from pathlib import Path

import pandas as pd

from caiman.report.data import FINISHED, Collected
from caiman.report.stats import BOOTSTRAP_REPS, BOOTSTRAP_SEED, CONFIDENCE, shared_seeds
from caiman.report.style import task_title

DECIMALS = 4
INTS = ("seeds", "seeds_expected", "iter_50", "iter_80", "tasks", "seed", "progress", "iterations")
FLOATS = ("final_mean", "final_std", "auc", "iqm", "iqm_lo", "iqm_hi", "poi", "poi_lo", "poi_hi")
MISSING_COLUMNS = ["task", "variant", "label", "seed", "hash", "status", "progress", "iterations"]


def fmt_float(value: object, decimals: int = DECIMALS) -> str:
    """Fixed decimals, half-up after dropping float noise (0.028749999999 and 0.02875 both give 0.0288);
    empty for missing values; never '-0.0000'."""
    if value is None or value is pd.NA:
        return ""
    x = float(value)
    if math.isnan(x):
        return ""
    step = Decimal(1).scaleb(-decimals)
    exact = Decimal(repr(round(x, 10))).quantize(step, rounding=ROUND_HALF_UP, context=Context(prec=80))
    return f"{exact:f}" if exact != 0 else f"{0:.{decimals}f}"


def fmt_int(value: object) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return ""
    return str(int(value))


def as_text(frame: pd.DataFrame, ints: tuple[str, ...] = (), floats: tuple[str, ...] = ()) -> pd.DataFrame:
    """Every cell as its CSV text: `ints` as integers, `floats` with DECIMALS, the rest as strings."""
    out = {}
    for col in frame.columns:
        values = frame[col].tolist()
        if col in ints:
            out[col] = [fmt_int(v) for v in values]
        elif col in floats:
            out[col] = [fmt_float(v) for v in values]
        else:
            out[col] = ["" if v is None or v is pd.NA else str(v) for v in values]
    return pd.DataFrame(out, columns=list(frame.columns))


def write_csv(
    frame: pd.DataFrame, path: Path, ints: tuple[str, ...] = INTS, floats: tuple[str, ...] = FLOATS
) -> Path:
    """A deterministic CSV: fixed decimals, '\\n' line ends, no index."""
    as_text(frame, ints, floats).to_csv(path, index=False, lineterminator="\n")
    return path


def missing_frame(collected: Collected) -> pd.DataFrame:
    """The expected runs that are not FINISHED: missing (no run), RUNNING, FAILED, KILLED..."""
    return collected.unfinished[MISSING_COLUMNS].reset_index(drop=True)


# --------------------------------------------------------------------------- markdown


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _interval(point: object, lo: object, hi: object) -> str:
    p = fmt_float(point)
    return f"{p} [{fmt_float(lo)}, {fmt_float(hi)}]" if p else ""


def _mean_std(mean: object, std: object) -> str:
    m = fmt_float(mean)
    return f"{m} ± {fmt_float(std)}" if m else ""


def run_counts(collected: Collected) -> str:
    exp = collected.expected
    done = int((exp["status"] == FINISHED).sum())
    return f"{done} of {len(exp)} expected runs finished"


def summary_markdown(
    collected: Collected,
    summary: pd.DataFrame,
    aggregate: pd.DataFrame,
    reference: str | None,
    notes: list[str],
) -> str:
    """summary.md: per-task tables, the aggregate over tasks, missing runs and notes."""
    ref_label = (
        summary.loc[summary["variant"] == reference, "label"].iloc[0]
        if reference in set(summary["variant"])
        else None
    )
    poi_head = f"P({ref_label} > method) [95% CI]" if ref_label else "P(improvement)"
    lines = [f"# {collected.experiment}: summary", ""]
    lines += [f"Profile `{collected.profile}`; {run_counts(collected)}; source: {collected.source}.", ""]
    if not (collected.expected["status"] != "missing").any():
        lines += [
            f"**No runs of this experiment were found** (profile `{collected.profile}`): "
            f"all {len(collected.expected)} expected runs are missing.",
            "",
        ]
    lines += [
        "Final success: success rate at the last evaluation, mean ± std over seeds (population std, ddof=0). "
        "50% / 80% at: first evaluated iteration where the mean curve reaches it (empty: never). "
        "AUC: trapezoid area under the mean curve over the iteration span, divided by the span. "
        f"IQM: interquartile mean of final success with a {CONFIDENCE:.0%} percentile CI from a stratified "
        f"bootstrap over seeds ({BOOTSTRAP_REPS} resamples, seed {BOOTSTRAP_SEED}). "
        "P(X > Y): probability of improvement (Mann-Whitney U / (n_x n_y), ties 1/2), averaged over tasks. "
        "Only FINISHED runs count.",
        "",
        "## Per task",
    ]
    head = ["method", "seeds", "final success", "50% at", "80% at", "AUC", "IQM [95% CI]", poi_head]
    for task, grp in summary.groupby("task", sort=False):
        rows = [
            [
                r.label,
                f"{r.seeds}/{r.seeds_expected}",
                _mean_std(r.final_mean, r.final_std),
                fmt_int(r.iter_50),
                fmt_int(r.iter_80),
                fmt_float(r.auc),
                _interval(r.iqm, r.iqm_lo, r.iqm_hi),
                _interval(r.poi, r.poi_lo, r.poi_hi),
            ]
            for r in grp.itertuples(index=False)
        ]
        lines += ["", f"### {task_title(task)} (`{task}`)", "", *_md_table(head, rows)]
    lines += ["", "## Over all tasks", "", *_added_seeds_note(collected.expected)]
    rows = [
        [
            r.label,
            str(r.tasks),
            str(r.seeds),
            _interval(r.iqm, r.iqm_lo, r.iqm_hi),
            _interval(r.poi, r.poi_lo, r.poi_hi),
        ]
        for r in aggregate.itertuples(index=False)
    ]
    lines += _md_table(["method", "tasks", "seeds", "IQM [95% CI]", poi_head], rows)
    lines += ["", "## Missing or unfinished runs", ""]
    missing = missing_frame(collected)
    if missing.empty:
        lines.append(f"None: all {len(collected.expected)} expected runs finished.")
    else:
        rows = [
            [
                r.task,
                r.label,
                str(r.seed),
                f"`{r.hash}`",
                r.status,
                f"{fmt_int(r.progress) or '-'}/{r.iterations}",
            ]
            for r in missing.itertuples(index=False)
        ]
        lines += _md_table(["task", "method", "seed", "hash", "status", "iteration"], rows)
    if notes:
        lines += ["", "## Notes", "", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def _added_seeds_note(expected: pd.DataFrame) -> list[str]:
    """A line (and a blank) naming the seeds some task x method adds beyond those every one runs, which
    count in their task's row only; nothing when every cell runs the same seeds."""
    shared = set(shared_seeds(expected))
    added = [
        f"{task_title(task)} / {grp['label'].iloc[0]}: {', '.join(map(str, extra))}"
        for (task, _), grp in expected.groupby(["task", "variant"], sort=False)
        if (extra := sorted(set(grp["seed"]) - shared))
    ]
    if not added:
        return []
    return [
        f"Over the seeds every task and method runs ({', '.join(map(str, sorted(shared)))}); the seeds "
        f"some add count in their task's row only: {'; '.join(added)}.",
        "",
    ]


def readme_markdown(
    collected: Collected,
    command: str,
    figures: dict[str, str],
    task_pictures: dict[str, str],
    notes: list[str],
) -> str:
    """README.md: what was run, the exact command, the figures, the runs with their spec hashes."""
    lines = [f"# {collected.experiment}", ""]
    if collected.description:
        lines += [collected.description, ""]
    lines += ["Produced by:", "", "```", command, "```", ""]
    lines += [f"Profile `{collected.profile}`; {run_counts(collected)}; source: {collected.source}.", ""]
    lines += budget_lines(collected)
    if not (collected.expected["status"] != "missing").any():
        lines += ["**No runs of this experiment were found**: the figures are empty.", ""]
    for title, path in figures.items():
        pdf = Path(path).with_suffix(".pdf").as_posix()
        lines += [f"## {title}", "", f"![{title}]({path})", "", f"PDF: [{pdf}]({pdf})", ""]
    lines += [
        "Statistics: [summary.md](summary.md) ([summary.csv](summary.csv), [aggregate.csv](aggregate.csv)); "
        "missing or unfinished runs: [missing.csv](missing.csv); eval curves of every run: "
        "[histories.csv](histories.csv) (rebuild this report from it with `--from-export`).",
        "",
    ]
    if task_pictures:
        lines += ["## Tasks", ""]
        lines += [f"![{task}]({path})" for task, path in task_pictures.items()]
        lines.append("")
    lines += ["## Runs", ""]
    seconds = run_seconds(collected)
    done = [seconds[r.hash] for r in collected.expected.itertuples(index=False) if r.status == FINISHED]
    done = [x for x in done if math.isfinite(x)]
    if done:
        lines += [
            f"Compute: {sum(done) / 3600:.1f} h summed over {len(done)} finished runs (each run's timed "
            "rollouts, updates and evaluations; runs share the machine's cores, so the wall time of a "
            "sweep with W workers is roughly this divided by W).",
            "",
        ]
    rows = [
        [r.task, r.label, str(r.seed), f"`{r.hash}`", r.status, _minutes(seconds.get(r.hash, math.nan))]
        for r in collected.expected.itertuples(index=False)
    ]
    lines += _md_table(["task", "method", "seed", "spec hash", "status", "compute (min)"], rows)
    if notes:
        lines += ["", "## Notes", "", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def run_seconds(collected: Collected) -> dict[str, float]:
    """Compute time (s) per run hash, from the histories' train_s (NaN where unknown)."""
    rows = collected.histories.drop_duplicates("hash")
    return dict(zip(rows["hash"], rows["train_s"].astype(float), strict=True))


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f}" if math.isfinite(seconds) else ""


def budget_lines(collected: Collected) -> list[str]:
    """The budget the runs were trained with (per task) and how they were made."""
    sweep = f"caiman sweep {collected.experiment} --profile {collected.profile}"
    lines = ["## Budget", ""]
    if collected.profile_description:
        lines += [f"Profile `{collected.profile}`: {collected.profile_description}", ""]
    head = [
        "task",
        "iterations",
        "envs",
        "HL steps / iteration",
        "eval every",
        "eval episodes",
        "HL / physics dt (s)",
    ]
    rows, seen = [], set()
    for spec in collected.specs:
        t, tr = spec.task, spec.train
        row = [
            t.name,
            str(tr.iterations),
            str(tr.num_envs),
            str(tr.steps_per_iteration),
            str(tr.eval_interval),
            str(tr.eval_episodes),
            f"{t.hl_dt:g} / {t.physics_dt:g}",
        ]
        if tuple(row) not in seen:
            seen.add(tuple(row))
            rows.append(row)
    lines += _md_table(head, rows)
    lines += [
        "",
        f"The runs come from `{sweep}` (with any `--workers`; rerunning it resumes unfinished runs "
        "and skips finished ones).",
        "",
    ]
    return lines
