"""`caiman ui`: the MLflow UI on the configured store, bound to loopback unless told otherwise."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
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


@pytest.mark.slow
def test_ui_serves_the_store_on_loopback_only(tmp_path: Path, monkeypatch) -> None:
    use_store(tmp_path, monkeypatch)
    monkeypatch.chdir(tmp_path)
    from caiman.track.store import ensure_experiment

    ensure_experiment("visible-in-ui")
    port = free_port()
    exe = Path(sys.executable).with_name("caiman")
    proc = subprocess.Popen(
        [str(exe), "ui", "--port", str(port)],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.time() + 90
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2)
                break
            except OSError:
                assert proc.poll() is None, "caiman ui exited"
                assert time.time() < deadline, "the UI did not come up in 90 s"
                time.sleep(0.5)
        req = urllib.request.Request(
            f"http://127.0.0.1:{port}/api/2.0/mlflow/experiments/search",
            data=b'{"max_results": 50}',
            headers={"Content-Type": "application/json"},
        )
        names = [e["name"] for e in json.load(urllib.request.urlopen(req, timeout=10))["experiments"]]
        assert "visible-in-ui" in names
        addrs = _listening(port)
        assert addrs and all(a in ("0100007F", "00000000000000000000000001000000") for a in addrs), addrs
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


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
def test_sigterm_to_caiman_ui_leaves_no_process_and_descriptions_show(tmp_path: Path, monkeypatch) -> None:
    """SIGTERM to the `caiman ui` pid alone (not its group) stops the server and all its workers; the
    experiments caiman created carry their YAML description (the UI's Description column)."""
    use_store(tmp_path, monkeypatch)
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
        found = rest(
            f"http://127.0.0.1:{port}", "/api/2.0/mlflow/experiments/get-by-name?experiment_name=smoke"
        )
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
