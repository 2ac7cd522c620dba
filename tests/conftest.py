"""Shared fixtures: the catalog, a user registry folder, and an in-process CLI runner."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from caiman.catalog import Catalog

REPO = Path(__file__).resolve().parents[1]


def load_script(relative: str):
    """A script of the repository that is not a package module (experiments/...) as a module."""
    import importlib.util

    path = REPO / relative
    found = importlib.util.spec_from_file_location(path.stem, path)
    assert found is not None and found.loader is not None
    module = importlib.util.module_from_spec(found)
    found.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def catalog() -> Catalog:
    return Catalog([])


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def cli(capsys, monkeypatch):
    """Run `caiman ARGS` in this process through the real entry point; returns code, stdout, stderr."""
    from caiman import cli as cli_module

    def run(*args: str) -> CliResult:
        monkeypatch.setattr(sys, "argv", ["caiman", *args])
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:
            cli_module.main()
        captured = capsys.readouterr()
        return CliResult(int(exc.value.code or 0), captured.out, captured.err)

    return run


@pytest.fixture
def user_registry(tmp_path: Path) -> Path:
    """An empty user catalog folder with the four kinds."""
    for kind in ("tasks", "methods", "profiles", "experiments"):
        (tmp_path / kind).mkdir()
    return tmp_path


@pytest.fixture
def one_torch_thread():
    """torch on one thread for the test, restored afterwards (timings and results stay comparable)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
