"""One process trains a run at a time, and `status` tells a run whose process is gone from one that
trains: a real sweep stuck mid-run (a `hang` fault) holds its run's lock, a second sweep of the same
experiment leaves that run to it; the first sweep is then killed with its whole session (SIGKILL,
as when a machine's session ends), the store still says RUNNING, `status` says INTERRUPTED, and
the next sweep resumes the run to a complete history."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from .tracking import (
    assert_sweep_complete,
    caiman_cmd,
    run_cli,
    sweep_workers,
    use_store,
    wait_until,
    write_experiment,
)


def _runs(experiment: str) -> list:
    from caiman.track.query import experiment_runs

    return list(experiment_runs(experiment).itertuples())


def _run():
    try:
        runs = _runs("one")
    except Exception:  # the store may be busy or not created yet
        return None
    return runs[0] if runs else None


def test_a_run_another_process_trains_is_left_to_it_and_a_dead_ones_is_flagged(
    tmp_path: Path, monkeypatch
) -> None:
    from caiman.orchestrate.runlock import Holder, gone

    use_store(tmp_path, monkeypatch)
    registry = write_experiment(
        tmp_path / "catalog", "one", [{"tasks": ["single_object"], "methods": ["heuristics"]}]
    )
    sweep = ("--catalog", str(registry), "sweep", "one", "--retries", "0", "--no-gifs", "--threads", "1")
    stuck = subprocess.Popen(
        caiman_cmd(*sweep),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, "CAIMAN_FAULT": "hang@4"},
    )
    try:
        run = wait_until(lambda: (r := _run()) is not None and r.iteration >= 3 and r, 180, "iteration 3")
        (worker,) = wait_until(lambda: sweep_workers(stuck.pid), 30, "the stuck sweep's worker")
        holder = Holder.parse(run.holder)
        assert holder == Holder(worker, socket.gethostname()), run.holder  # the run's caiman.holder tag

        second = run_cli(*sweep)
        assert second.code == 0, second.out + second.err
        assert "1 runs: 1 busy" in second.out, second.out
        assert f"BUSY single_object/heuristics/s0 [{run.hash}]: being trained by pid {worker}" in second.err
        again = _run()
        assert (again.run_id, again.status, again.iteration) == (run.run_id, "RUNNING", 3)  # untouched

        alive = run_cli("--catalog", str(registry), "status", "one")
        assert alive.code == 0 and "RUNNING" in alive.out and "INTERRUPTED" not in alive.out, alive.out
    finally:
        os.killpg(stuck.pid, signal.SIGKILL)  # the session ends: driver and worker die, nothing is told
        stuck.wait()
    wait_until(lambda: gone(holder), 30, "the stuck worker's end")

    assert _run().status == "RUNNING"  # the store was not told
    dead = run_cli("--catalog", str(registry), "status", "one")
    assert dead.code == 0, dead.out + dead.err
    assert "1 interrupted" in dead.out and f"INTERRUPTED single_object/heuristics/s0 [{run.hash}]" in dead.out
    assert "the same sweep resumes them" in dead.out

    resumed = run_cli(*sweep)
    assert resumed.code == 0, resumed.out + resumed.err
    assert "1 runs: 1 finished" in resumed.out
    (done,) = assert_sweep_complete("one", 6, 3)
    assert done.run_id == run.run_id  # the same MLflow run, resumed


def test_the_lock_is_one_holder_at_a_time_and_a_busy_new_run_is_not_created(
    tmp_path: Path, monkeypatch
) -> None:
    """The lock refuses a second holder (another open file, as another process has) and frees on
    release; a run whose lock is held before it exists is BUSY: no MLflow run is made or failed."""
    from caiman.catalog import Catalog
    from caiman.orchestrate.execute import execute, run_lock_path
    from caiman.orchestrate.expand import resolve_single
    from caiman.orchestrate.runlock import Holder, RunBusyError, gone, run_lock
    from caiman.track.store import ensure_experiment

    use_store(tmp_path, monkeypatch)
    path = tmp_path / "x" / "a.lock"
    busy = pytest.raises(RunBusyError, match=f"being trained by pid {os.getpid()} on ")
    with run_lock(path), busy, run_lock(path):
        pass
    with run_lock(path):  # released
        pass
    me = Holder.this_process()
    assert Holder.parse(str(me)) == me and Holder.parse("junk") is None
    assert not gone(me) and not gone(Holder(me.pid, "elsewhere"))
    dead = subprocess.Popen(["true"])
    dead.wait()
    assert gone(Holder(dead.pid, me.host))

    spec = resolve_single(Catalog([]), "single_object", "heuristics", 0, "smoke")
    with run_lock(run_lock_path(spec.hash, ensure_experiment(spec.experiment))):
        outcome = execute(spec, nthread=1, gifs=False)
    assert (outcome.status, outcome.run_id) == ("BUSY", None), outcome
    assert f"being trained by pid {os.getpid()}" in outcome.error
    assert _runs("adhoc") == []


def test_status_reads_runs_with_and_without_a_holder(tmp_path: Path, monkeypatch) -> None:
    """Two RUNNING runs of one experiment: one whose holder process is gone (INTERRUPTED) and one made
    before runs named their holder (RUNNING: it cannot tell)."""
    from caiman.catalog import Catalog
    from caiman.orchestrate.expand import expand
    from caiman.orchestrate.runlock import Holder
    from caiman.track.run import HOLDER_TAG, RunTracker

    use_store(tmp_path, monkeypatch)
    registry = write_experiment(
        tmp_path / "catalog",
        "two",
        [{"tasks": ["single_object"], "methods": ["heuristics"]}],
        seeds=[0, 1],
        profiles={"smoke": {"seeds": [0, 1]}},
    )
    dead = subprocess.Popen(["true"])
    dead.wait()
    first, second = expand(Catalog([registry]), "two")
    RunTracker.open(first).set_tags({HOLDER_TAG: str(Holder(dead.pid, socket.gethostname()))})
    RunTracker.open(second)  # no holder tag
    status = run_cli("--catalog", str(registry), "status", "two")
    assert status.code == 0, status.out + status.err
    assert "1 interrupted, 1 running" in status.out, status.out
    assert f"INTERRUPTED {first.run_name} [{first.hash}]" in status.out
    # no checkpoint was written: its duration is unknown, not 0 s
    assert re.search(rf"{first.hash} │ INTERRUPTED │ \S+\s+│ -\s+│ -\s+│", status.out), status.out
