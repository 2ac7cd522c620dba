"""The tidy eval histories as CSV: written by every report, read back to rebuild it without MLflow.

One row per (run, evaluated iteration); a run with no evaluation yet has one row with empty
iteration/success. `train_s` is the run's compute time (its timed training phases and evaluations,
caiman.report.data.store_train_seconds), repeated on each of its rows. Floats are written as Python's shortest round-trip repr, so reading the file back
gives the same numbers and rewriting it gives the same bytes.
"""

from __future__ import annotations

import io
import math
import warnings
from pathlib import Path

import pandas as pd

from caiman.errors import SpecError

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
    """Read a histories CSV written by `write_histories` (every column as text first: hashes stay hex).

    A file that is not one (empty, not text, not CSV, columns missing, a value that does not parse)
    raises SpecError naming the file and what is wrong."""
    source = str(path)
    bad = "not a caiman histories CSV"
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SpecError(source, f"cannot read: {exc.strerror or exc}") from None
    try:
        text: str | None = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = None
    if text is None or "\0" in text:
        raise SpecError(source, f"not a text file (not UTF-8), {bad}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)  # a row longer than the header
            raw = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, index_col=False)
    except pd.errors.EmptyDataError:
        raise SpecError(
            source, f"empty file, {bad} (expected the header {','.join(HISTORY_COLUMNS)})"
        ) from None
    except pd.errors.ParserWarning:
        raise SpecError(source, f"{bad}: a row has more cells than the header") from None
    except (pd.errors.ParserError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise SpecError(source, f"{bad}: {first}") from None
    raw = raw.fillna("")  # cells missing at the end of a short row
    for col in OPTIONAL_COLUMNS:
        if col not in raw.columns:
            raw[col] = ""
    missing = [c for c in HISTORY_COLUMNS if c not in raw.columns]
    if missing:
        raise SpecError(source, f"{bad}; missing columns: {', '.join(missing)}")
    frame = raw[HISTORY_COLUMNS].copy()
    for col in INT_COLUMNS:
        frame[col] = pd.array([_parse(int, v, source, col, i) for i, v in enumerate(raw[col])], dtype="Int64")
    for col in FLOAT_COLUMNS:
        frame[col] = [_parse(float, v, source, col, i) for i, v in enumerate(raw[col])]
    return frame


def _parse(kind: type, text: str, source: str, col: str, row: int) -> object:
    """One cell of an int or float column: empty is missing (NA / NaN); anything else must parse."""
    if text == "":
        return pd.NA if kind is int else float("nan")
    try:
        return kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        # row 1 is the header line: data row i is line i + 2
        raise SpecError(source, f"line {row + 2}: expected {what} or nothing, got {text!r}", col) from None
