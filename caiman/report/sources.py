"""Where a report comes from: the MLflow store when it holds runs of the experiment, else the
committed `<out>/histories.csv` (with the overrides its export.json records), else nothing."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from caiman.report.manifest import read_manifest, set_args

HISTORIES_FILE = "histories.csv"


@dataclass(frozen=True)
class ReportSource:
    """One experiment's source: `source` is "mlflow", the Path of a histories.csv, or None (neither)."""

    experiment: str
    source: str | Path | None
    profile: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)

    def describe(self, store: str) -> str:
        """In words, for the command's output: which source was used."""
        if self.source is None:
            return f"no runs in {store} and no {HISTORIES_FILE} to rebuild from"
        if self.source == "mlflow":
            return f"from the runs in {store}"
        sets = set_args(self.overrides)
        return f"from the export {self.source}" + (f" with {sets}" if sets else "")


def store_has_runs(experiment: str) -> bool:
    """Whether the configured store holds any caiman run of `experiment` (a missing store holds none)."""
    from caiman.track.query import experiment_runs

    return not experiment_runs(experiment).empty


def choose_source(experiment: str, out: Path, overrides: dict[str, Any] | None = None) -> ReportSource:
    """The store if it has runs of `experiment`; else `out/histories.csv` with the profile and
    overrides of its export.json (`overrides` given here win); else a source of None."""
    # an experiment given as a YAML path is tracked under its name, the file's stem
    name = Path(experiment).stem if str(experiment).endswith((".yaml", ".yml")) else experiment
    if store_has_runs(name):
        return ReportSource(experiment, "mlflow", None, dict(overrides or {}))
    histories = Path(out) / HISTORIES_FILE
    if not histories.is_file():
        return ReportSource(experiment, None, None, dict(overrides or {}))
    manifest = read_manifest(histories)
    recorded = dict(manifest.overrides) if manifest is not None else {}
    profile = manifest.profile if manifest is not None else None
    return ReportSource(experiment, histories, profile, {**recorded, **(overrides or {})})
