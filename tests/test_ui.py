"""`caiman ui`: the MLflow UI on the configured store, bound to loopback unless told otherwise."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest

from .tracking import children, free_port, rest, use_store, wait_until


def _listening(port: int) -> list[str]:
    """Local addresses (hex, from /proc/net/tcp) listening on `port`."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if int(p, 16) == port and state == "0A":  # LISTEN
                found.append(addr)
    return found


def _alive(pid: int) -> bool:
    """Whether `pid` is a live process (a zombie waiting for its parent counts as gone)."""
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        for child in children(todo.pop()):
            found.append(child)
            todo.append(child)
    return found


@pytest.mark.slow
def test_ui_serves_the_store_on_loopback_only_and_sigterm_leaves_no_process(
    tmp_path: Path, monkeypatch
) -> None:
    """One `caiman ui` (starting the server costs ~15 s, so one test checks it from every side): it
    serves the configured store, listens on loopback only, shows the YAML description of the
    experiments caiman created (the UI's Description column), and SIGTERM to its pid alone (not its
    group) stops the server and all its workers."""
    use_store(tmp_path, monkeypatch)
    monkeypatch.chdir(tmp_path)
    from caiman.catalog import Catalog
    from caiman.track.store import ensure_experiment

    ensure_experiment("smoke")
    port = free_port()
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("caiman")), "ui", "--port", str(port)],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_until(lambda: _healthy(port, proc), 120, "the UI's /health", every=0.5)
        url = f"http://127.0.0.1:{port}"
        listed = rest(url, "/api/2.0/mlflow/experiments/search", {"max_results": 50})
        assert "smoke" in [e["name"] for e in listed["experiments"]]
        addrs = _listening(port)
        assert addrs and all(a in ("0100007F", "00000000000000000000000001000000") for a in addrs), addrs
        found = rest(url, "/api/2.0/mlflow/experiments/get-by-name?experiment_name=smoke")
        tags = {t["key"]: t["value"] for t in found["experiment"]["tags"]}
        assert tags["mlflow.note.content"] == Catalog([]).experiment("smoke").description
        family = _descendants(proc.pid)
        assert family, "the server has no worker processes"
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
        wait_until(lambda: not any(_alive(p) for p in family), 30, f"server processes {family} to exit")
        assert not _listening(port)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def _healthy(port: int, proc: subprocess.Popen) -> bool:
    assert proc.poll() is None, "caiman ui exited"
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2):  # noqa: S310
            return True
    except OSError:
        return False
