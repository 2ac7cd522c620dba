"""Security basics: nothing read from a file or the command line is run as code, checkpoints load
only tensors and plain data, registered models load only from this store's own run artifacts.
(The UI's loopback binding is tested in test_ui.py, YAML spec files' safe loading in test_cli.py.)"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest
import torch
import yaml

from caiman.catalog import Catalog
from caiman.orchestrate.expand import resolve_single
from caiman.orchestrate.transfer import transfer_specs

from .conftest import REPO
from .tracking import use_store

# Calls that would run code from data: builtins, unsafe deserialisers, shells.
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__"}
FORBIDDEN_ATTRS = {
    ("pickle", "load"),
    ("pickle", "loads"),
    ("yaml", "load"),
    ("yaml", "unsafe_load"),
    ("yaml", "full_load"),
    ("marshal", "loads"),
    ("os", "system"),
}


def _calls(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            yield node


def _safe_yaml_load(call: ast.Call) -> bool:
    """yaml.load(..., Loader=UniqueKeyLoader): the catalog's loader, a SafeLoader (checked below)."""
    loader = {k.arg: k.value for k in call.keywords}.get("Loader")
    return (
        isinstance(call.func, ast.Attribute)
        and isinstance(loader, ast.Name)
        and loader.id == "UniqueKeyLoader"
    )


def test_the_catalogs_yaml_loader_is_safe() -> None:
    from caiman.catalog import UniqueKeyLoader, parse_yaml

    assert issubclass(UniqueKeyLoader, yaml.SafeLoader)
    with pytest.raises(yaml.YAMLError):  # no python/object tags, as with safe_load
        parse_yaml("!!python/object/apply:os.system ['true']")


def test_the_package_has_no_call_that_runs_data_as_code() -> None:
    found = []
    for path in sorted((REPO / "caiman").rglob("*.py")):
        for call in _calls(ast.parse(path.read_text(), str(path))):
            fn = call.func
            where = f"{path.relative_to(REPO)}:{call.lineno}"
            if isinstance(fn, ast.Name) and fn.id in FORBIDDEN_CALLS:
                found.append(f"{where} {fn.id}()")
            if isinstance(fn, ast.Attribute) and isinstance(fn.value, ast.Name):
                if (fn.value.id, fn.attr) in FORBIDDEN_ATTRS and not _safe_yaml_load(call):
                    found.append(f"{where} {fn.value.id}.{fn.attr}()")
                if (fn.value.id, fn.attr) == ("torch", "load"):
                    weights_only = {k.arg: k.value for k in call.keywords}.get("weights_only")
                    if not (isinstance(weights_only, ast.Constant) and weights_only.value is True):
                        found.append(f"{where} torch.load without weights_only=True")
            for kw in call.keywords:
                if kw.arg == "shell" and isinstance(kw.value, ast.Constant) and kw.value.value is True:
                    found.append(f"{where} shell=True")
    assert found == []


def test_code_in_a_string_field_stays_a_string(cli, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    code = f"__import__('os').system('touch {marker}')"
    res = cli("show", "smoke", "--set", f"method.label={code}")
    assert res.code == 0 and not marker.exists()
    run = resolve_single(Catalog([]), "single_object", "caiman", 0, "smoke", {"method.label": code})
    assert run.method.label == code and not marker.exists()


def test_a_space_file_with_a_python_tag_runs_nothing(cli, tmp_path: Path, monkeypatch) -> None:
    use_store(tmp_path, monkeypatch, copy=False)
    marker = tmp_path / "pwned"
    space = tmp_path / "space.yaml"
    space.write_text(f"params: !!python/object/apply:os.system ['touch {marker}']\n")
    res = cli("tune", "smoke", "--space", str(space), "--trials", "1")
    assert res.code == 2 and "space.yaml" in res.err and not marker.exists()


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_tampered_checkpoint_is_refused_not_executed(cli, tmp_path: Path, monkeypatch) -> None:
    """A checkpoint.pt in the run's folder that carries a pickled call: resuming refuses to load it
    (never runs it), says so in one line, sets it aside and trains the run afresh."""
    from caiman.orchestrate.execute import run_workdir
    from caiman.track.run import RunTracker

    use_store(tmp_path, monkeypatch)
    marker = tmp_path / "pwned"
    run = resolve_single(Catalog([]), "single_object", "heuristics", 0, "smoke", {})
    tracker = RunTracker.open(run)
    tracker.fail("stopped")
    folder = run_workdir(run.hash, tracker.run_id)
    folder.mkdir(parents=True)
    torch.save({"iteration": 3, "alg": _Payload(marker)}, folder / "checkpoint.pt")
    res = cli("run", "--task", "single_object", "--method", "heuristics", "--profile", "smoke")
    assert res.code == 0 and not marker.exists(), (res.out, res.err)
    assert "the safe loader refused it" in res.err and "weights_only" not in res.out + res.err
    assert (folder / "checkpoint.pt.damaged").is_file()


def test_a_model_version_outside_the_store_is_refused(cli, tmp_path: Path, monkeypatch) -> None:
    """residual-single_wall registered with a source folder no run of this store owns: transfer
    refuses it (one line, exit 2) and starts no run."""
    from mlflow.tracking import MlflowClient

    uri = use_store(tmp_path, monkeypatch)
    outside = tmp_path / "elsewhere" / "dynamics"
    outside.mkdir(parents=True)
    torch.save({"weights": torch.zeros(1)}, outside / "model.pt")
    c = MlflowClient(tracking_uri=uri, registry_uri=uri)
    c.create_registered_model("residual-single_wall")
    # tagged as the run paper-transfer's seed 0 pins, so the default pin finds it
    (pretrained,) = transfer_specs(
        Catalog.from_env(), "single_wall", "single_wall_random_target", "smoke", [0], scratch=False
    )
    tags = {"caiman.hash": pretrained.residual_alias.removeprefix("run:")}
    c.create_model_version("residual-single_wall", source=outside.as_uri(), tags=tags)
    res = cli("transfer", "--from", "single_wall", "--profile", "smoke")
    assert res.code == 2, (res.out, res.err)
    assert len(res.err.strip().splitlines()) == 1 and "refusing to load it" in res.err
    exp = c.get_experiment_by_name("paper-transfer")
    assert exp is None or c.search_runs([exp.experiment_id]) == []

    # A real run's id does not help a source outside that run's artifacts.
    exp_id = c.create_experiment("other", artifact_location=(tmp_path / "mlartifacts" / "other").as_uri())
    real = c.create_run(exp_id)
    c.create_model_version("residual-single_wall", source=outside.as_uri(), run_id=real.info.run_id)
    res = cli("transfer", "--from", "single_wall", "--profile", "smoke", "--alias", "latest")
    assert res.code == 2 and "outside its run's artifacts" in res.err, res.err


def test_spec_files_are_plain_data() -> None:
    """Every shipped YAML parses with the safe loader (no tags that would need an unsafe one)."""
    files = sorted([*(REPO / "registry").rglob("*.yaml"), *(REPO / "experiments").rglob("*.yaml")])
    assert len(files) >= 15
    for path in files:
        assert isinstance(yaml.safe_load(path.read_text()), dict), path
