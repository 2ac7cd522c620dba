"""`caiman ui`: the MLflow UI on the configured store, bound to loopback unless told otherwise."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from .tracking import free_port, use_store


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
