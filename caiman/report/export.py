"""The tidy eval histories as CSV: written by every report, read back to rebuild it without MLflow.

One row per (run, evaluated iteration); a run with no evaluation yet has one row with empty
iteration/success. `train_s` is the run's compute time (its timed training phases and evaluations,
caiman.report.data.store_train_seconds), repeated on each of its rows. Floats are written as Python's shortest round-trip repr, so reading the file back
gives the same numbers and rewriting it gives the same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

HISTORY_COLUMNS = [
    "experiment",
    "profile",
    "task",
    "variant",
    "label",
    "method",
    "seed",
    "hash",
    "status",
    "progress",
    "iteration",
    "success",
    "final_distance",
    "train_s",
]
INT_COLUMNS = ("seed", "progress", "iteration")
FLOAT_COLUMNS = ("success", "final_distance", "train_s")
OPTIONAL_COLUMNS = ("train_s",)  # absent from exports written before it existed


def _int_text(value: object) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)) or value is pd.NA:
        return ""
    return str(int(value))


def _float_text(value: object) -> str:
    if value is None or value is pd.NA or math.isnan(float(value)):
        return ""
    return repr(float(value))


def histories_text(frame: pd.DataFrame) -> pd.DataFrame:
    """The frame as strings, exactly as they go into the CSV."""
    out = pd.DataFrame({c: frame[c].astype(object) for c in HISTORY_COLUMNS}) if len(frame) else None
    if out is None:
        return pd.DataFrame(columns=HISTORY_COLUMNS)
    for col in INT_COLUMNS:
        out[col] = [_int_text(v) for v in out[col]]
    for col in FLOAT_COLUMNS:
        out[col] = [_float_text(v) for v in out[col]]
    for col in set(HISTORY_COLUMNS) - set(INT_COLUMNS) - set(FLOAT_COLUMNS):
        out[col] = ["" if v is None else str(v) for v in out[col]]
    return out


def write_histories(frame: pd.DataFrame, path: Path) -> Path:
    """Write tidy histories (HISTORY_COLUMNS) to `path`, deterministically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    histories_text(frame).to_csv(path, index=False, lineterminator="\n")
    return path


def read_histories(path: Path) -> pd.DataFrame:
    """Read a histories CSV written by `write_histories` (every column as text first: hashes stay hex)."""
    raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    for col in OPTIONAL_COLUMNS:
        if col not in raw.columns:
            raw[col] = ""
    missing = [c for c in HISTORY_COLUMNS if c not in raw.columns]
    if missing:
        raise ValueError(f"{path}: not a caiman histories CSV (missing columns: {', '.join(missing)})")
    frame = raw[HISTORY_COLUMNS].copy()
    for col in INT_COLUMNS:
        frame[col] = pd.array([int(v) if v != "" else pd.NA for v in raw[col]], dtype="Int64")
    for col in FLOAT_COLUMNS:
        frame[col] = [float(v) if v != "" else float("nan") for v in raw[col]]
    return frame
