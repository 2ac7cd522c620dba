"""A sweep whose worker is SIGKILLed mid-run: the driver records the run FAILED, and the next
invocation resumes it into the same MLflow run with every metric step exactly once."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

from .tracking import caiman_cmd, steps, sweep_workers, use_store, wait_until, write_experiment

ITERATIONS = 18


def _runs():
    from caiman.track.query import experiment_runs

    return experiment_runs("one")


def _progress() -> int:
    try:
        runs = _runs()
    except Exception:  # the store may be busy or not created yet
        return 0
    return int(runs.iteration.max()) if len(runs) else 0


def test_killed_worker_resumes_into_the_same_run(tmp_path: Path, monkeypatch) -> None:
    use_store(tmp_path, monkeypatch)
    registry = write_experiment(
        tmp_path / "catalog", "one", [{"tasks": ["single_object"], "methods": ["caiman"]}]
    )
    cmd = caiman_cmd(
        "--catalog", str(registry), "sweep", "one", "--retries", "0", "--no-gifs",
        "--set", f"train.iterations={ITERATIONS}",
    )  # fmt: skip
    driver = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        wait_until(lambda: _progress() >= 3, 180, "the first checkpoint's metrics in MLflow", every=0.1)
        (worker,) = sweep_workers(driver.pid)
        os.kill(worker, signal.SIGKILL)
        out, err = driver.communicate(timeout=120)
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait()
    assert driver.returncode == 1, out + err
    assert "1 failed" in out and "worker exited with code -9" in err
    (killed,) = _runs().itertuples()
    assert killed.status == "FAILED" and 3 <= killed.iteration < ITERATIONS  # it died mid-run
    from caiman.track.store import client

    tags = client().get_run(killed.run_id).data.tags
    assert "code -9" in tags["caiman.error"]
    assert tags["caiman.threads"] == str(os.cpu_count())  # one worker: every core

    done = subprocess.run([*cmd, "--threads", "1"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 runs: 1 finished" in done.stdout
    (run,) = _runs().itertuples()  # one MLflow run for the hash: the same one
    assert run.run_id == killed.run_id and run.status == "FINISHED" and run.iteration == ITERATIONS
    assert client().get_run(run.run_id).data.tags["caiman.threads"] == "1"  # --threads reached the resume
    assert steps(run.run_id, "progress/iteration") == list(range(ITERATIONS + 1))
    for key in ("reward/total", "cai/mean", "loss/value", "dynamics/loss"):
        assert steps(run.run_id, key) == list(range(1, ITERATIONS + 1)), key
    assert steps(run.run_id, "eval/success_rate") == [*range(0, ITERATIONS, 3), ITERATIONS]
