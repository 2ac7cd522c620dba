"""experiments/queue.sh: sweeps run in the order given, each step with its own options, into a store
outside the work tree (a real sqlite MLflow store, the smoke budget, the shipped .venv's CLI)."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from .conftest import REPO

QUEUE = REPO / "experiments" / "queue.sh"
STEPS = [
    "experiments/smoke.yaml --task single_object --method heuristics",
    "experiments/smoke.yaml --task single_object --method rnd_full",
]

pytestmark = pytest.mark.skipif(not (REPO / ".venv/bin/caiman").exists(), reason="needs `make install`")


def _queue(store: Path, *steps: str, wait: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "WAIT": "1" if wait else "0", "WORKERS": "1", "THREADS": "1"}
    env.pop("MLFLOW_TRACKING_URI", None)
    return subprocess.run(
        ["bash", str(QUEUE), str(REPO), str(store), *steps],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_steps_run_in_order_with_their_own_options(tmp_path: Path) -> None:
    store = tmp_path / "store"
    res = _queue(store, *STEPS)
    assert res.returncode == 0, res.stderr
    log = (store / "queue-smoke.log").read_text()  # the queue's log, named after its first step
    marks = re.findall(r"^=== \S+ (start|end) (.+?)(?: \(code \w+\)| rc=(\d+))?$", log, re.M)
    assert [(kind, step) for kind, step, _ in marks] == [
        ("start", STEPS[0]),
        ("end", STEPS[0]),
        ("start", STEPS[1]),
        ("end", STEPS[1]),
    ]
    assert [rc for kind, _, rc in marks if kind == "end"] == ["0", "0"]
    status = subprocess.run(
        [str(REPO / ".venv/bin/caiman"), "status", "smoke", "--task", "single_object"],
        env={**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{store}/mlflow.db"},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = {
        m.group(1): m.group(2)
        for m in re.finditer(r"│ single_object │ (\w+)\s+│.*?│ (FINISHED|MISSING) ", status)
    }
    # the two steps' methods ran, the other four of the experiment's single_object runs did not
    assert rows["heuristics"] == rows["rnd_full"] == "FINISHED"
    assert sorted(m for m, s in rows.items() if s == "MISSING") == [
        "cai_kinematic",
        "cai_learned",
        "caiman",
        "rnd_object",
    ]


def test_a_missing_experiment_is_refused_before_anything_starts(tmp_path: Path) -> None:
    store = tmp_path / "store"
    res = _queue(store, STEPS[0], "experiments/nope.yaml --seed 0", wait=False)
    assert res.returncode == 2
    assert (
        res.stderr.strip()
        == f"error: step 'experiments/nope.yaml --seed 0': no experiment YAML experiments/nope.yaml in {REPO}"
    )
    assert not store.exists()


def test_a_second_queue_of_the_same_experiment_gets_its_own_log(tmp_path: Path) -> None:
    """While a queue named after smoke is alive, the next one logs to queue-smoke-2.log; once it is
    gone, its name is free again. The step fails at once on a bad task, and its end line says so."""
    store = tmp_path / "store"
    store.mkdir()
    step = "experiments/smoke.yaml --task nope"
    alive = subprocess.Popen(["sleep", "60"], start_new_session=True)  # stands for a running queue
    try:
        (store / "queue-smoke.pgid").write_text(f"{alive.pid}\n")
        assert _queue(store, step).returncode == 0
        assert not (store / "queue-smoke.log").exists()
        second = (store / "queue-smoke-2.log").read_text()
        assert f"start {step}" in second and f"end {step} rc=2" in second, second
    finally:
        alive.kill()
        alive.wait()
    assert _queue(store, step).returncode == 0
    assert f"start {step}" in (store / "queue-smoke.log").read_text()
