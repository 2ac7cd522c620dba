"""Faults during a sweep: each ends with a clear status, and the next `caiman sweep` completes every
run into the same MLflow runs, with no gap and no duplicate in any metric's steps.

Faults inside training come from caiman/faults.py (CAIMAN_FAULT, once per run with CAIMAN_FAULT_ONCE);
signals, disks and servers are the real thing (SIGKILL/SIGINT/SIGTERM, tmpfs mounts, `mlflow server`).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

import pytest

from caiman.catalog import Catalog
from caiman.orchestrate.expand import expand

from .tracking import (
    MlflowServer,
    assert_sweep_complete,
    caiman_cmd,
    remount,
    run_checkpoint,
    sweep_workers,
    tmpfs,
    use_store,
    wait_until,
    write_experiment,
)

GROUPS = [{"tasks": ["single_object"], "methods": ["heuristics", "caiman"]}]


def _setup(tmp_path: Path, monkeypatch, iterations: int, eval_interval: int = 3, store: bool = True):
    if store:
        use_store(tmp_path, monkeypatch)
    registry = write_experiment(tmp_path / "catalog", "faults", GROUPS)
    sets = [f"train.iterations={iterations}", f"train.eval_interval={eval_interval}"]
    cmd = caiman_cmd("--catalog", str(registry), "sweep", "faults", "--no-gifs", "--workers", "2")
    for item in sets:
        cmd += ["--set", item]
    specs = expand(Catalog([registry]), "faults", None, dict(s.split("=") for s in sets))
    return cmd, {s.method.name: s for s in specs}


def _progress(experiment: str = "faults") -> int:
    from caiman.track.query import experiment_runs

    try:
        runs = experiment_runs(experiment)
    except Exception:  # the store may be busy, not created yet, or (on purpose) away
        return 0
    return int(runs.iteration.min()) if len(runs) == len(GROUPS[0]["methods"]) else 0


def _sweep(cmd: list[str], *extra: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*cmd, *extra], capture_output=True, text=True, timeout=timeout)


def test_exception_inside_training_fails_only_that_run_and_a_rerun_completes(
    tmp_path: Path, monkeypatch
) -> None:
    cmd, specs = _setup(tmp_path, monkeypatch, iterations=9)
    monkeypatch.setenv("CAIMAN_FAULT", f"raise@4/{specs['caiman'].hash}")
    monkeypatch.setenv("CAIMAN_FAULT_ONCE", str(tmp_path / "fired"))
    first = _sweep(cmd, "--retries", "0")
    assert first.returncode == 1, first.stdout + first.stderr
    assert "2 runs: 1 failed, 1 finished" in first.stdout
    assert f"FAILED single_object/caiman/s0 [{specs['caiman'].hash}]: InjectedFault" in first.stderr
    from caiman.track.query import experiment_runs
    from caiman.track.store import client

    by_method = {r.method: r for r in experiment_runs("faults").itertuples()}
    assert by_method["caiman"].status == "FAILED" and by_method["heuristics"].status == "FINISHED"
    error = client().get_run(by_method["caiman"].run_id).data.tags["caiman.error"]
    assert "InjectedFault: injected fault at iteration 4" in error  # the traceback is kept in the run

    second = _sweep(cmd, "--retries", "0")
    assert second.returncode == 0, second.stdout + second.stderr
    assert "2 runs: 1 finished, 1 skipped" in second.stdout
    runs = assert_sweep_complete("faults", iterations=9, eval_interval=3)
    assert {r.run_id for r in runs} == {r.run_id for r in by_method.values()}  # the same MLflow runs


def test_crash_exception_and_nan_are_retried_within_one_invocation(tmp_path: Path, monkeypatch) -> None:
    """A worker that dies (os._exit), one that raises and a physics blow-up, in one `--retries 1` sweep."""
    cmd, specs = _setup(tmp_path, monkeypatch, iterations=9)
    faults = [f"exit@5/{specs['heuristics'].hash}", f"raise@2/{specs['caiman'].hash}", "nan@7:4"]
    monkeypatch.setenv("CAIMAN_FAULT", ",".join(faults))
    monkeypatch.setenv("CAIMAN_FAULT_ONCE", str(tmp_path / "fired"))
    res = _sweep(cmd, "--retries", "1")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 runs: 2 finished" in res.stdout
    assert len(list((tmp_path / "fired").iterdir())) == 4  # every fault fired (nan in both runs)
    runs = assert_sweep_complete("faults", iterations=9, eval_interval=3)
    from caiman.track.query import metric_history

    for run in runs:  # the blown-up envs were reset and counted; every logged value stayed finite
        unstable = metric_history(run.run_id, "env/unstable_resets")
        assert unstable.value.sum() > 0, run.method
        assert metric_history(run.run_id, "reward/total").value.map(float).notna().all()


# Long enough that a signal sent after the first checkpoints (iteration 3) finds both runs training
# (a smoke iteration takes ~0.1 s; the driver is signalled within ~0.1 s of the checkpoints), short
# enough that the rerun which completes them stays cheap.
LONG, LONG_EVAL = 40, 20


def _driver_training_two_runs(tmp_path: Path, monkeypatch):
    """A `caiman sweep` driver whose two workers have written their first checkpoints."""
    cmd, _ = _setup(tmp_path, monkeypatch, iterations=LONG, eval_interval=LONG_EVAL)
    driver = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: _progress() >= 3, 240, "both runs' first checkpoints", every=0.1)
        workers = sweep_workers(driver.pid)
        assert len(workers) == 2
    except BaseException:
        driver.kill()
        driver.wait()
        raise
    return cmd, driver, workers


@pytest.mark.parametrize(
    "sig, code",
    [pytest.param(signal.SIGINT, 130, marks=pytest.mark.soak), (signal.SIGTERM, 143)],
    ids=["SIGINT", "SIGTERM"],
)
def test_driver_signal_stops_cleanly_and_a_rerun_completes(tmp_path: Path, monkeypatch, sig, code) -> None:
    cmd, driver, workers = _driver_training_two_runs(tmp_path, monkeypatch)
    out, err = _output(driver, 90, lambda: driver.send_signal(sig))
    assert driver.returncode == code, out + err
    assert f"interrupted by {sig.name}" in err and "Traceback" not in err
    assert "2 killed" in out and "failed" not in out  # stopped, not broken
    assert not any(Path(f"/proc/{w}").exists() for w in workers)  # no orphaned worker keeps training
    from caiman.track.query import experiment_runs

    stopped = list(experiment_runs("faults").itertuples())
    assert {r.status for r in stopped} == {"KILLED"}
    assert all(3 <= r.iteration < LONG for r in stopped)

    rerun = _sweep(cmd, "--retries", "0")
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    runs = assert_sweep_complete("faults", iterations=LONG, eval_interval=LONG_EVAL)
    assert {r.run_id for r in runs} == {r.run_id for r in stopped}


def test_a_stop_signal_to_the_workers_alone_marks_their_runs_killed_not_failed(
    tmp_path: Path, monkeypatch
) -> None:
    """SIGTERM to the workers, not their driver: each run ends KILLED "interrupted", resumable, and is
    not retried as a failure would be (--retries is 1); the sweep exits 1, naming both."""
    cmd, driver, workers = _driver_training_two_runs(tmp_path, monkeypatch)
    out, err = _output(driver, 120, lambda: [os.kill(w, signal.SIGTERM) for w in workers])
    assert driver.returncode == 1, out + err
    assert "2 killed" in out and "failed" not in out and "Traceback" not in err, out + err
    from caiman.track.query import experiment_runs

    runs = list(experiment_runs("faults").itertuples())
    assert [r.status for r in runs] == ["KILLED", "KILLED"] and all(3 <= r.iteration < LONG for r in runs)
    for r in runs:
        assert f"KILLED {r.task}/{r.method}/s{r.seed} [{r.hash}]: interrupted" in err
    sets = cmd[cmd.index("--set") :]  # the same specs (hashes) as the sweep's
    status = subprocess.run(
        cmd[: cmd.index("sweep")] + ["status", "faults", *sets], capture_output=True, text=True, timeout=120
    )
    assert "2 killed" in status.stdout and "the same sweep resumes it" in status.stdout, status.stdout


def test_workers_do_not_outlive_a_sigkilled_driver(tmp_path: Path, monkeypatch) -> None:
    """SIGKILL gives the driver no chance to stop its workers: each notices the driver is gone,
    marks its run KILLED "interrupted" and exits, leaving a checkpoint to resume from."""
    cmd, driver, workers = _driver_training_two_runs(tmp_path, monkeypatch)
    try:
        driver.kill()
        driver.communicate(timeout=30)
        wait_until(lambda: not any(_alive(w) for w in workers), 60, "the orphaned workers to exit")
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    from caiman.learn.checkpoint import load_checkpoint
    from caiman.track.query import experiment_runs

    stopped = list(experiment_runs("faults").itertuples())
    assert {r.status for r in stopped} == {"KILLED"} and all(3 <= r.iteration < LONG for r in stopped)
    # each run left a loadable checkpoint at or past the iteration MLflow holds; that a rerun resumes
    # KILLED "interrupted" runs into the same MLflow runs is the SIGTERM test's (one rerun is enough)
    for r in stopped:
        kept = load_checkpoint(run_checkpoint(tmp_path / ".caiman" / "runs", r.hash))
        assert r.iteration <= kept["iteration"] < LONG


def _output(driver: subprocess.Popen, timeout: float, act: Callable[[], object]) -> tuple[str, str]:
    """`act()`, then the driver's stdout and stderr once it exits; killed if either step fails or it
    still runs after `timeout`."""
    try:
        act()
        return driver.communicate(timeout=timeout)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()


def _alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.soak
def test_full_disk_keeps_the_last_checkpoint_and_a_rerun_completes(tmp_path: Path, monkeypatch) -> None:
    cmd, specs = _setup(tmp_path, monkeypatch, iterations=150, eval_interval=50)
    with tmpfs(tmp_path / "disk", "48m") as disk:
        monkeypatch.setenv("CAIMAN_WORKDIR", str(disk))
        driver = subprocess.Popen(
            cmd + ["--retries", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        try:
            wait_until(lambda: _progress() >= 3, 240, "both runs' first checkpoints", every=0.1)
            with open(disk / "filler", "wb") as fh:  # fill the disk while both runs train
                try:
                    while True:
                        fh.write(b"\0" * (1 << 16))
                        fh.flush()
                except OSError as exc:
                    assert exc.errno == 28
            out, err = driver.communicate(timeout=120)
        finally:
            if driver.poll() is None:
                driver.kill()
                driver.wait()
        assert driver.returncode == 1, out + err
        assert "2 runs: 2 failed" in out and "No space left on device" in err
        from caiman.learn.checkpoint import load_checkpoint

        for spec in specs.values():
            folder = run_checkpoint(disk, spec.hash).parent
            assert not list(folder.glob(".checkpoint.pt.tmp*"))  # the half-written file was removed
            kept = load_checkpoint(folder / "checkpoint.pt")  # the previous checkpoint still loads
            assert kept["iteration"] % 3 == 0 and 3 <= kept["iteration"] < 150
        (disk / "filler").unlink()
        rerun = _sweep(cmd, "--retries", "0")
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert_sweep_complete("faults", iterations=150, eval_interval=50)


def test_read_only_artifact_folder_fails_clearly_and_a_rerun_completes(tmp_path: Path, monkeypatch) -> None:
    cmd, _ = _setup(tmp_path, monkeypatch, iterations=9)
    with tmpfs(tmp_path / "mlartifacts", "64m") as artifacts:
        remount(artifacts, "ro")
        first = _sweep(cmd, "--retries", "0")
        assert first.returncode == 1, first.stdout + first.stderr
        assert "2 runs: 2 failed" in first.stdout and "Read-only file system" in first.stderr
        remount(artifacts, "rw")
        second = _sweep(cmd, "--retries", "0")
        assert second.returncode == 0, second.stdout + second.stderr
        assert_sweep_complete("faults", iterations=9, eval_interval=3)
        assert any(artifacts.rglob("checkpoint.pt"))  # the artifacts did land there in the end


@pytest.mark.soak
def test_tracking_server_that_goes_away_and_comes_back(tmp_path: Path, monkeypatch) -> None:
    """The server is SIGKILLed mid-sweep and restarted on the same port ~10 s later: MLflow's client
    retries carry the runs over the gap and the sweep finishes in the same invocation."""
    server = MlflowServer(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", server.start())
    monkeypatch.setenv("CAIMAN_EVAL_GIFS", "0")
    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    cmd, _ = _setup(tmp_path, monkeypatch, iterations=120, eval_interval=40, store=False)
    driver = subprocess.Popen(
        cmd + ["--retries", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        wait_until(lambda: _progress() >= 3, 240, "both runs' first checkpoints", every=0.2)
        server.stop(signal.SIGKILL)
        time.sleep(4)
        with pytest.raises(OSError):  # the server really is away during the gap ...
            urllib.request.urlopen(f"{server.url}/health", timeout=2)  # noqa: S310 (loopback)
        assert driver.poll() is None  # ... while the sweep is still training through it
        server.start()
        out, err = driver.communicate(timeout=300)
        assert driver.returncode == 0, out + err
        assert "2 runs: 2 finished" in out
        assert_sweep_complete("faults", iterations=120, eval_interval=40)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        server.stop()


WRITER = """
import sys, torch
from collections.abc import Callable
from pathlib import Path
from caiman.learn.checkpoint import atomic_torch_save
path = Path(sys.argv[1])
i = 0
while True:
    atomic_torch_save({"i": i, "blob": torch.full((400_000,), float(i))}, path)
    print(i, flush=True)
    i += 1
"""


def test_a_kill_during_a_checkpoint_write_leaves_the_previous_one_usable(tmp_path: Path) -> None:
    from caiman.learn.checkpoint import load_checkpoint

    path = tmp_path / "checkpoint.pt"
    rng = random.Random(0)
    kills = 0
    for _ in range(8):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
        first = proc.stdout.readline()  # at least one complete checkpoint from this writer
        assert first.strip().isdigit()
        time.sleep(rng.uniform(0.0, 0.3))
        proc.kill()
        proc.wait()
        written = [int(x) for x in [first, *proc.stdout.read().split()] if str(x).strip()]
        kills += 1
        state = load_checkpoint(path)
        # the file is one complete write: the last reported one, or the one in flight had its rename
        assert state["i"] in (written[-1], written[-1] + 1)
        assert bool((state["blob"] == float(state["i"])).all())
    assert kills == 8
    assert len(list(tmp_path.glob(".checkpoint.pt.tmp*"))) <= 1  # the next writer removes a dead one's file


def test_a_worker_dying_mid_message_blocks_no_other_worker(catalog: Catalog) -> None:
    """The driver's side of a worker killed while writing: its pipe ends inside a message, and the
    other worker's messages still arrive (with one shared queue, the dead worker would keep its lock)."""
    import multiprocessing as mp
    import os
    import struct

    from caiman.orchestrate.sweep import RunState, _drain

    dead, alive = expand(catalog, "smoke", "smoke")[:2]
    ctx = mp.get_context("spawn")
    (dead_in, dead_out), (alive_in, alive_out) = ctx.Pipe(duplex=False), ctx.Pipe(duplex=False)
    os.write(dead_out.fileno(), struct.pack("!i", 100) + b"truncated")  # a header for 100 bytes, then 9
    dead_out.close()
    alive_out.send(("progress", alive.hash, 3, 0.25))
    alive_out.send(("done", alive.hash, "FINISHED", 0.5, None))
    by_hash = {dead.hash: RunState(dead, status="RUNNING"), alive.hash: RunState(alive, status="RUNNING")}
    _drain({dead.hash: dead_in, alive.hash: alive_in}, by_hash, timeout=1.0)
    assert by_hash[alive.hash].status == "FINISHED" and by_hash[alive.hash].last_success == 0.5
    assert by_hash[dead.hash].status == "RUNNING"  # left for the driver's dead-worker check to fail
