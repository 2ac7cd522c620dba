"""Collect an experiment's results: the expected RunSpecs matched by hash to MLflow runs (or to an
exported histories CSV), as tidy eval curves plus the list of missing and unfinished runs."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from caiman.catalog import Catalog
from caiman.orchestrate.expand import expand, resolve_profile
from caiman.report.export import HISTORY_COLUMNS, read_histories, write_histories
from caiman.report.style import variant_label
from caiman.spec import RunSpec
from caiman.track.query import PROGRESS_KEY, metric_history, short_history

FINISHED = "FINISHED"
INCOMPLETE = "INCOMPLETE"  # FINISHED in the store with a history shorter than its spec implies
MISSING = "missing"
SUCCESS_KEY = "eval/success_rate"
DISTANCE_KEY = "eval/final_distance"
EXPECTED_COLUMNS = [
    "task",
    "variant",
    "label",
    "method",
    "seed",
    "hash",
    "iterations",
    "eval_interval",
    "status",
    "progress",
]
RUN_TABLE_COLUMNS = ["hash", "profile", "status", "progress", "start_time", "run_id"]
CURVE_COLUMNS = ["iteration", "success", "final_distance"]


@dataclass
class Collected:
    """Everything a report is computed from."""

    experiment: str
    profile: str
    specs: list[RunSpec]
    expected: pd.DataFrame  # EXPECTED_COLUMNS, one row per RunSpec in expansion order
    histories: pd.DataFrame  # HISTORY_COLUMNS, matched runs of any status
    ignored: pd.DataFrame  # RUN_TABLE_COLUMNS: runs in the source whose hash is not expected
    source: str
    description: str = ""
    profile_description: str = ""
    incomplete: dict[str, str] = field(default_factory=dict)  # hash -> what its history lacks

    @property
    def finished(self) -> pd.DataFrame:
        """Histories of FINISHED runs only (what the statistics and figures use)."""
        return self.histories[self.histories["status"] == FINISHED].reset_index(drop=True)

    @property
    def unfinished(self) -> pd.DataFrame:
        """Expected runs that are missing, running, failed or killed."""
        return self.expected[self.expected["status"] != FINISHED].reset_index(drop=True)


def expected_frame(specs: Iterable[RunSpec]) -> pd.DataFrame:
    """One row per RunSpec: task, variant, its legend label, method, seed, hash and the eval schedule."""
    rows = [
        {
            "task": s.task.name,
            "variant": s.variant,
            "label": variant_label(s.variant, s.method.name, s.method.label),
            "method": s.method.name,
            "seed": s.seed,
            "hash": s.hash,
            "iterations": s.train.iterations,
            "eval_interval": s.train.eval_interval,
            "status": MISSING,
            "progress": pd.NA,
        }
        for s in specs
    ]
    return pd.DataFrame(rows, columns=EXPECTED_COLUMNS)


def choose_profile(default: str, profiles: Iterable[str | None]) -> str:
    """The experiment's default profile if it has runs (or nothing has); else the most frequent one."""
    counts = pd.Series([p for p in profiles if p]).value_counts()
    if counts.empty or default in counts.index:
        return default
    best = counts.max()
    return sorted(p for p, n in counts.items() if n == best)[0]


def pick_runs(table: pd.DataFrame) -> pd.DataFrame:
    """One run per hash: FINISHED first, then the furthest progress, then the oldest."""
    if table.empty:
        return table
    ranked = table.assign(
        _unfinished=(table["status"] != FINISHED).astype(int),
        _progress=-pd.to_numeric(table["progress"], errors="coerce").fillna(-1),
        _start=pd.to_numeric(table["start_time"], errors="coerce").fillna(0),
    )
    ranked = ranked.sort_values(["hash", "_unfinished", "_progress", "_start"], kind="stable")
    return ranked.drop_duplicates("hash")[RUN_TABLE_COLUMNS].reset_index(drop=True)


# --------------------------------------------------------------------------- sources


def store_runs(experiment: str) -> pd.DataFrame:
    """RUN_TABLE_COLUMNS of every caiman run of an MLflow experiment (empty when it does not exist)."""
    from caiman.track.query import experiment_runs

    runs = experiment_runs(experiment).rename(columns={"iteration": "progress"})
    return runs[RUN_TABLE_COLUMNS].reset_index(drop=True)


def store_curve(run_id: str) -> pd.DataFrame:
    """iteration, success, final_distance of one MLflow run (one row per evaluated iteration)."""
    from caiman.track.query import metric_history

    success = metric_history(run_id, SUCCESS_KEY).drop_duplicates("step", keep="last")
    distance = metric_history(run_id, DISTANCE_KEY).drop_duplicates("step", keep="last")
    curve = success.rename(columns={"step": "iteration", "value": "success"}).merge(
        distance.rename(columns={"step": "iteration", "value": "final_distance"}), on="iteration", how="left"
    )
    return curve[CURVE_COLUMNS]


TIMED_PHASES = ("perf/collect_s", "perf/learn_s", "perf/dynamics_s", "perf/eval_s")


def store_train_seconds(run_id: str) -> float:
    """A run's compute time (s): the sum of its timed phases over every logged iteration (rollouts
    with CAI, PPO updates, dynamics updates, evaluations). Unlike the MLflow run's start-to-end span
    it leaves out time between interruption and resume; a process stopped (SIGSTOP) inside a phase
    still counts."""
    from caiman.track.query import metric_history

    total = 0.0
    for key in TIMED_PHASES:
        total += float(metric_history(run_id, key).drop_duplicates("step", keep="last")["value"].sum())
    return total


def export_runs(frame: pd.DataFrame, experiment: str) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """The run table and the per-hash curves held in an exported histories frame."""
    rows = frame[frame["experiment"] == experiment]
    runs = rows.drop_duplicates("hash").assign(start_time=0, run_id=None)[RUN_TABLE_COLUMNS]
    curves = {
        h: grp.dropna(subset=["iteration"])[CURVE_COLUMNS] for h, grp in rows.groupby("hash", sort=False)
    }
    return runs.reset_index(drop=True), curves


def exported_only(
    frame: pd.DataFrame, experiment: str, expected: set[str], store: pd.DataFrame
) -> pd.DataFrame:
    """The export's run rows (RUN_TABLE_COLUMNS but start_time/run_id) that are FINISHED, expected,
    and not FINISHED in the `store` run table: what a report from the store alone would drop."""
    runs = export_runs(frame, experiment)[0]
    done = set(store.loc[store["status"] == FINISHED, "hash"])
    held = runs[(runs["status"] == FINISHED) & runs["hash"].isin(expected) & ~runs["hash"].isin(done)]
    return held[["hash", "profile", "status", "progress"]].reset_index(drop=True)


def finished_hashes(path: Path, experiment: str) -> set[str]:
    """The hashes of `experiment`'s FINISHED runs in the histories CSV at `path`."""
    runs = export_runs(read_histories(path), experiment)[0]
    return set(runs.loc[runs["status"] == FINISHED, "hash"])


def export_train_seconds(frame: pd.DataFrame, experiment: str) -> dict[str, float]:
    """The per-hash compute time held in an exported histories frame."""
    rows = frame[frame["experiment"] == experiment].drop_duplicates("hash")
    return dict(zip(rows["hash"], rows["train_s"].astype(float), strict=True))


# --------------------------------------------------------------------------- collect


def relative(path: Path) -> str:
    """`path` relative to the working folder when inside it (what a committed README may name)."""
    try:
        return path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def from_store(source: str | Path) -> bool:
    """Whether a report `source` is the configured MLflow store ("mlflow") rather than an export's path."""
    return isinstance(source, str) and source == "mlflow"


def collect(
    experiment: str,
    profile: str | None = None,
    source: str | Path = "mlflow",
    catalog: Catalog | None = None,
    overrides: dict[str, Any] | None = None,
    keep: Path | None = None,
) -> Collected:
    """Expected RunSpecs (profile: given, else inferred from the runs) matched to the source's runs.

    A run FINISHED in the store whose history is shorter than its spec implies (an evaluation or
    an iteration missing) gets status INCOMPLETE: it is listed, never counted as finished.
    `keep` (with the store as source): an exported histories.csv whose FINISHED runs stand in for
    expected runs the store does not hold finished (a store lost or started afresh); the source
    line names how many."""
    catalog = catalog or Catalog.from_env()
    exp = catalog.experiment(experiment)
    exported: dict[str, pd.DataFrame] | None = None
    seconds: dict[str, float] = {}
    kept: dict[str, pd.DataFrame] = {}
    if from_store(source):
        from caiman.track.store import store_label

        table, where = store_runs(exp.name), store_label()
    else:
        frame = read_histories(Path(source))
        table, exported = export_runs(frame, exp.name)
        seconds = export_train_seconds(frame, exp.name)
        where = f"exported histories {relative(Path(source))}"
    profile = profile or choose_profile(exp.default_profile, table["profile"])
    specs = expand(catalog, experiment, profile, overrides or {})
    expected = expected_frame(specs)
    picked = pick_runs(table[table["hash"].isin(set(expected["hash"]))])
    ignored = table[~table["hash"].isin(set(expected["hash"]))].reset_index(drop=True)
    if keep is not None and from_store(source):
        frame = read_histories(Path(keep))
        held = exported_only(frame, exp.name, set(expected["hash"]), picked)
        kept = {h: c for h, c in export_runs(frame, exp.name)[1].items() if h in set(held["hash"])}
        seconds = {h: s for h, s in export_train_seconds(frame, exp.name).items() if h in kept}
        stand_in = held.assign(start_time=0, run_id=None)[RUN_TABLE_COLUMNS]
        picked = pd.concat([picked[~picked["hash"].isin(kept)], stand_in], ignore_index=True)
        where += f" and {len(kept)} finished runs kept from exported histories {relative(Path(keep))}"
    by_hash = picked.set_index("hash")
    expected["status"] = [by_hash["status"].get(h, MISSING) for h in expected["hash"]]
    expected["progress"] = pd.array(
        [
            int(by_hash["progress"][h]) if h in by_hash.index and pd.notna(by_hash["progress"][h]) else pd.NA
            for h in expected["hash"]
        ],
        dtype="Int64",
    )
    parts = []
    incomplete: dict[str, str] = {}
    for i, row in expected[expected["status"] != MISSING].iterrows():
        if exported is not None or row.hash in kept:
            curves = exported if exported is not None else kept
            curve = curves.get(row.hash, pd.DataFrame(columns=CURVE_COLUMNS))
            train_s = seconds.get(row.hash, float("nan"))
            progress = None
        else:
            run_id = by_hash["run_id"][row.hash]
            curve = store_curve(run_id)
            train_s = store_train_seconds(run_id)
            progress = set(metric_history(run_id, PROGRESS_KEY)["step"].astype(int))
        if row.status == FINISHED:
            evals = set(pd.to_numeric(curve["iteration"], errors="coerce").dropna().astype(int))
            why = short_history(evals, progress, int(row.iterations), int(row.eval_interval))
            if why is not None:  # FINISHED in the store, but never trained through: not counted
                expected.loc[i, "status"] = row.status = INCOMPLETE
                incomplete[row.hash] = why
        parts.append(_history_rows(exp.name, profile, row, curve, train_s))
    histories = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=HISTORY_COLUMNS)
    histories = _typed(histories)
    return Collected(
        exp.name,
        profile,
        specs,
        expected,
        histories,
        ignored,
        where,
        exp.description,
        resolve_profile(catalog, exp, profile, catalog.source("experiments", experiment)).spec.description,
        incomplete,
    )


def _history_rows(
    experiment: str, profile: str, run, curve: pd.DataFrame, train_s: float = float("nan")
) -> pd.DataFrame:
    """Tidy rows of one run; a run without evaluations gets one row with empty iteration/success."""
    curve = curve.sort_values("iteration", kind="stable").reset_index(drop=True)
    if curve.empty:
        curve = pd.DataFrame(
            {"iteration": [pd.NA], "success": [float("nan")], "final_distance": [float("nan")]}
        )
    meta = {
        "experiment": experiment,
        "profile": profile,
        "task": run.task,
        "variant": run.variant,
        "label": run.label,
        "method": run.method,
        "seed": run.seed,
        "hash": run.hash,
        "status": run.status,
        "progress": run.progress,
        "train_s": train_s,
    }
    out = pd.DataFrame({k: [v] * len(curve) for k, v in meta.items()})
    for col in CURVE_COLUMNS:
        out[col] = curve[col].to_numpy()
    return out[HISTORY_COLUMNS]


def _typed(frame: pd.DataFrame) -> pd.DataFrame:
    """Same dtypes whether the rows came from MLflow or from a CSV."""
    frame = frame.copy()
    for col in ("seed", "progress", "iteration"):
        frame[col] = pd.array([pd.NA if pd.isna(v) else int(v) for v in frame[col]], dtype="Int64")
    for col in ("success", "final_distance", "train_s"):
        frame[col] = pd.to_numeric(frame[col], errors="coerce").astype(float)
    return frame.reset_index(drop=True)


def export_histories(experiment: str, path: Path, profile: str | None = None) -> Path:
    """Write an experiment's tidy histories from the MLflow store to a CSV (what reports commit)."""
    return write_histories(collect(experiment, profile).histories, path)
