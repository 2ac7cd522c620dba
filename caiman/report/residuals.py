"""The registered residual models of an experiment's finished runs, exported beside its histories.

`residuals/<hash>/model.pt` is the file the run registered as `residual-<task>` (byte for byte) and
`residuals/<hash>/residual.json` says whose it is (task, seed, spec hash, profile, experiment,
sha256). A lost or fresh store gets them back with `caiman restore-residuals reports/EXPERIMENT`
(caiman.track.models.restore_residual) instead of training their runs again: paper-transfer's
pretrained runs pin their seed's single_wall residual by spec hash, and a store without it refuses
them.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from caiman.errors import SpecError
from caiman.report.data import Collected, from_store
from caiman.spec import RunSpec, run_alias

RESIDUALS_DIR = "residuals"
MANIFEST = "residual.json"
MODEL_FILE = "model.pt"
FIELDS = ("model", "task", "seed", "hash", "profile", "experiment", "version", "sha256")


@dataclass(frozen=True)
class ExportedResidual:
    """One exported residual: its folder and what residual.json says of it."""

    folder: Path
    task: str
    seed: int
    hash: str
    profile: str
    experiment: str

    @property
    def origin(self) -> str:
        """Where it came from, for the restored version's tag."""
        return f"{self.experiment}/{self.hash} ({self.folder})"


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _residual_hashes(collected: Collected) -> dict[str, RunSpec]:
    """hash -> RunSpec of the finished runs whose method trains a residual."""
    done = set(collected.finished["hash"])
    return {s.hash: s for s in collected.specs if s.method.dynamics == "residual" and s.hash in done}


def export_residuals(collected: Collected, source: str | Path, out: Path) -> list[Path]:
    """Write out/residuals/ for the collected finished residual runs: from the store, each run's
    registered model (a run the store lacks, kept from the export, keeps its folder); from an exported
    histories.csv, the folders beside it. Folders of runs no longer finished in the report are
    removed. Returns the files written."""
    wanted = _residual_hashes(collected)
    root = out / RESIDUALS_DIR
    written: list[Path] = []
    for spec_hash, spec in wanted.items():
        target = root / spec_hash
        if from_store(source):
            written += _from_store(spec, target, collected.experiment)
        else:
            beside = Path(source).parent / RESIDUALS_DIR / spec_hash
            if beside.resolve() != target.resolve() and (beside / MANIFEST).is_file():
                shutil.rmtree(target, ignore_errors=True)
                shutil.copytree(beside, target)
                written += [target / MODEL_FILE, target / MANIFEST]
    if root.is_dir():
        for folder in root.iterdir():
            if folder.name not in wanted and (folder / MANIFEST).is_file():
                shutil.rmtree(folder)
        if not any(root.iterdir()):
            root.rmdir()
    return written


def _from_store(spec: RunSpec, target: Path, experiment: str) -> list[Path]:
    """target/model.pt and residual.json from the store's version of `spec`'s residual (none: [])."""
    from caiman.track.models import model_name, resolve_residual

    try:
        version, model = resolve_residual(spec.task.name, run_alias(spec.hash))
    except SpecError:
        return []  # kept from the export: its folder, if any, stays as it is
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, target / MODEL_FILE)
    manifest = {
        "model": model_name(spec.task.name),
        "task": spec.task.name,
        "seed": spec.seed,
        "hash": spec.hash,
        "profile": spec.profile,
        "experiment": experiment,
        "version": version,
        "sha256": sha256(target / MODEL_FILE),
    }
    (target / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return [target / MODEL_FILE, target / MANIFEST]


def read_exported_residuals(folder: Path) -> list[ExportedResidual]:
    """Every residual exported under `folder` (an experiment's report folder, or its residuals/),
    checked: each residual.json has its fields and its model.pt the sha256 it names. A SpecError
    naming the file and field otherwise, before anything is restored."""
    folder = Path(folder)
    root = folder if folder.name == RESIDUALS_DIR else folder / RESIDUALS_DIR
    if not folder.is_dir():
        raise SpecError("FOLDER", f"no such folder: {folder}")
    manifests = sorted(root.glob(f"*/{MANIFEST}")) if root.is_dir() else []
    if not manifests:
        raise SpecError(
            "FOLDER",
            f"no exported residuals in {root} (*/{MANIFEST}): `caiman report EXPERIMENT` writes them "
            "from a store holding the experiment's finished CAIMAN runs",
        )
    return [_read_one(path) for path in manifests]


def _read_one(path: Path) -> ExportedResidual:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(str(path), f"not a residual manifest: {exc}") from None
    if not isinstance(data, dict):
        raise SpecError(str(path), "not a residual manifest: expected a JSON object")
    for key in FIELDS:
        if key not in data:
            raise SpecError(str(path), f"missing; expected the fields {', '.join(FIELDS)}", key)
    if not isinstance(data["seed"], int) or isinstance(data["seed"], bool):
        raise SpecError(str(path), f"expected an integer, got {data['seed']!r}", "seed")
    for key in ("task", "hash", "profile", "experiment", "sha256"):
        if not isinstance(data[key], str) or not data[key]:
            raise SpecError(str(path), f"expected a non-empty string, got {data[key]!r}", key)
    if data["hash"] != path.parent.name:
        raise SpecError(str(path), f"{data['hash']!r} is not its folder's name {path.parent.name!r}", "hash")
    model = path.parent / MODEL_FILE
    if not model.is_file():
        raise SpecError(str(model), "missing: the residual.json beside it names no model")
    if sha256(model) != data["sha256"]:
        raise SpecError(
            str(model), f"its sha256 is not {data['sha256']} (residual.json's): changed or damaged"
        )
    return ExportedResidual(
        path.parent,
        data["task"],
        data["seed"],
        data["hash"],
        data["profile"],
        data["experiment"],
    )
