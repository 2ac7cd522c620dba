"""Load: 16 short runs with 4 workers on one sqlite store (more writers than cores, so sqlite's lock
is contended all the time); afterwards every metric of every run is present, each step once."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from .tracking import assert_sweep_complete, caiman_cmd, use_store, write_experiment

pytestmark = pytest.mark.soak

TASKS = ["single_object", "single_wall", "multi_wall", "cart"]  # the smoke profile has one seed
METHODS = ["heuristics", "caiman", "rnd_object", "cai_learned"]


def test_sixteen_runs_four_workers_lose_nothing(tmp_path: Path, monkeypatch) -> None:
    use_store(tmp_path, monkeypatch)
    registry = write_experiment(tmp_path / "catalog", "load", [{"tasks": TASKS, "methods": METHODS}])
    cmd = caiman_cmd(
        "--catalog", str(registry), "sweep", "load", "--workers", "4", "--retries", "0", "--no-gifs",
        "--set", "train.iterations=6",
    )  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=1500)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "16 runs: 16 finished" in res.stdout
    runs = assert_sweep_complete("load", iterations=6, eval_interval=3)
    assert {(r.task, r.method) for r in runs} == {(t, m) for t in TASKS for m in METHODS}
