"""export.json beside a report's histories.csv: the experiment, profile and `--set` overrides it was
built with, so a rebuild from the export (`caiman report --all` on a store without those runs) applies
the same physics and matches every run's spec hash again."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from caiman.errors import SpecError

MANIFEST_FILE = "export.json"


@dataclass(frozen=True)
class Manifest:
    """What a histories.csv was built with."""

    experiment: str
    profile: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)


def manifest_path(histories: Path) -> Path:
    """export.json in the folder of `histories` (a histories.csv)."""
    return Path(histories).parent / MANIFEST_FILE


def write_manifest(manifest: Manifest, histories: Path) -> Path:
    """Write export.json beside `histories` (sorted keys, so an identical rebuild rewrites the same bytes)."""
    path = manifest_path(histories)
    data = {"experiment": manifest.experiment, "profile": manifest.profile, "overrides": manifest.overrides}
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return path


def read_manifest(histories: Path) -> Manifest | None:
    """The export.json beside `histories`, or None when there is none; a broken one is one SpecError."""
    path = manifest_path(histories)
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(str(path), f"not a caiman export manifest ({type(exc).__name__})") from None
    overrides = data.get("overrides") if isinstance(data, dict) else None
    if not isinstance(data, dict) or not isinstance(data.get("experiment"), str):
        raise SpecError(str(path), "not a caiman export manifest: expected an object with 'experiment'")
    if not isinstance(overrides or {}, dict) or not isinstance(data.get("profile") or "", str):
        raise SpecError(str(path), "'overrides' must be an object of dotted keys, 'profile' a string")
    return Manifest(data["experiment"], data.get("profile"), dict(overrides or {}))


def set_words(overrides: dict[str, Any]) -> list[str]:
    """The overrides as `--set`, `k=v` words of a command line; None is written `null`, which --set
    reads back as None."""
    words: list[str] = []
    for key, value in overrides.items():
        words += ["--set", f"{key}={'null' if value is None else value}"]
    return words


def set_args(overrides: dict[str, Any]) -> str:
    """The overrides as the `--set k=v` words of a command line, one string (empty when there are none)."""
    return " ".join(set_words(overrides))
