"""Helpers for the MLflow tests: a migrated sqlite store per test, a small user experiment, the CLI
in-process, a real `mlflow server`, and the worker processes of a running sweep."""

from __future__ import annotations

import atexit
import contextlib
import functools
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml

from .conftest import REPO

BIN = Path(sys.executable).parent


@functools.cache
def migrated_db() -> Path:
    """One empty sqlite store with MLflow's tables created (migrating costs seconds), copied per test."""
    from mlflow.tracking import MlflowClient

    folder = Path(tempfile.mkdtemp(prefix="caiman-mlflow-template-"))
    atexit.register(shutil.rmtree, folder, True)
    uri = f"sqlite:///{folder / 'mlflow.db'}"
    c = MlflowClient(tracking_uri=uri, registry_uri=uri)
    c.search_experiments()
    c.search_registered_models(max_results=1)
    return folder / "mlflow.db"


def use_store(folder: Path, monkeypatch, copy: bool = True) -> str:
    """Work in `folder` against its own sqlite store (a fresh copy of the migrated one with `copy`)."""
    db = folder / "mlflow.db"
    if copy:
        shutil.copyfile(migrated_db(), db)
    uri = f"sqlite:///{db}"
    monkeypatch.chdir(folder)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv("CAIMAN_EVAL_GIFS", "0")
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL") or "egl")
    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    monkeypatch.delenv("CAIMAN_WORKDIR", raising=False)
    monkeypatch.delenv("CAIMAN_CATALOG", raising=False)
    return uri


def write_experiment(root: Path, name: str, groups: list[dict], seeds: list[int] = (0,), **extra) -> Path:
    """A user catalog folder `root` holding experiment `name` (smoke profile by default)."""
    for kind in ("tasks", "methods", "profiles", "experiments"):
        (root / kind).mkdir(parents=True, exist_ok=True)
    data = {"default_profile": "smoke", "seeds": list(seeds), "groups": groups, **extra}
    (root / "experiments" / f"{name}.yaml").write_text(yaml.safe_dump(data))
    return root


@dataclass
class CliResult:
    code: int
    out: str
    err: str


def run_cli(*args: str) -> CliResult:
    """`caiman ARGS` in this process through the real entry point."""
    from caiman import cli as cli_module

    out, err = io.StringIO(), io.StringIO()
    argv = sys.argv
    sys.argv = ["caiman", *args]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                cli_module.main()
                code = 0
            except SystemExit as exc:
                code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return CliResult(code, out.getvalue(), err.getvalue())


def caiman_cmd(*args: str) -> list[str]:
    return [str(BIN / "caiman"), *args]


def wait_until(predicate: Callable[[], object], timeout: float, what: str, every: float = 0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def children(pid: int) -> list[int]:
    """Direct child processes of `pid` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.append(int(entry.name))
    return out


def cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def sweep_workers(driver_pid: int) -> list[int]:
    """The spawned worker processes of a `caiman sweep` driver (not multiprocessing's resource tracker)."""
    return [p for p in children(driver_pid) if "spawn_main" in cmdline(p)]


def steps(run_id: str, key: str) -> list[int]:
    """The steps of one metric's full history, in order."""
    from caiman.track.query import metric_history

    return metric_history(run_id, key)["step"].tolist()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rest(base: str, path: str, body: dict | None = None) -> dict:
    """GET (or POST with a JSON body) on the MLflow REST API."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        f"{base}{path}",
        data=data,
        headers={"Content-Type": "application/json"},
        method="GET" if body is None else "POST",
    )
    with urllib.request.urlopen(req, timeout=30) as resp:  # noqa: S310 (the test's own server)
        return json.loads(resp.read() or b"{}")


class MlflowServer:
    """A real `mlflow server` on 127.0.0.1 with a sqlite backend in `folder`; it can be stopped and
    started again on the same port (a tracking server that goes away and comes back)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        shutil.copyfile(migrated_db(), folder / "server.db")
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self._log = None

    def start(self, timeout: float = 120.0) -> str:
        self._log = open(self.folder / "server.log", "ab")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            [
                str(BIN / "mlflow"),
                "server",
                "--backend-store-uri",
                f"sqlite:///{self.folder / 'server.db'}",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--workers",
                "1",
            ],
            cwd=self.folder,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "MLFLOW_TRACKING_URI": "", "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"},
        )
        wait_until(self.healthy, timeout, "the mlflow server's /health", every=0.5)
        return self.url

    def healthy(self) -> bool:
        if self.proc is None or self.proc.poll() is not None:
            raise AssertionError(f"mlflow server exited: {(self.folder / 'server.log').read_text()[-2000:]}")
        try:
            with urllib.request.urlopen(f"{self.url}/health", timeout=2) as resp:  # noqa: S310
                return resp.status == 200
        except OSError:
            return False

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, sig)
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.proc = None
        if self._log is not None:
            self._log.close()
            self._log = None


@contextlib.contextmanager
def mlflow_server(folder: Path, timeout: float = 120.0) -> Iterator[str]:
    """A real `mlflow server` on 127.0.0.1 with a sqlite backend in `folder` (artifacts proxied into
    `folder/mlartifacts`); yields its URL and stops it at the end."""
    server = MlflowServer(folder)
    try:
        yield server.start(timeout)
    finally:
        server.stop()


TIMING_PREFIX = "perf/"  # wall-clock metrics: the only ones allowed to differ between identical runs


def assert_sweep_complete(experiment: str, iterations: int, eval_interval: int) -> list:
    """Every run of `experiment` in the store is FINISHED, one MLflow run per spec hash, and each
    metric's steps have no gap and no duplicate. Returns the runs (rows of experiment_runs)."""
    from caiman.track.query import experiment_runs
    from caiman.track.store import client

    runs = list(experiment_runs(experiment).itertuples())
    assert runs, f"no runs of {experiment}"
    hashes = [r.hash for r in runs]
    assert len(hashes) == len(set(hashes)), f"duplicate MLflow runs for a hash: {sorted(hashes)}"
    evals = [*range(0, iterations, eval_interval), iterations]
    for run in runs:
        assert run.status == "FINISHED" and run.iteration == iterations, run
        assert steps(run.run_id, "progress/iteration") == list(range(iterations + 1)), run.run_id
        assert steps(run.run_id, "eval/success_rate") == sorted(set(evals)), run.run_id
        for key in client().get_run(run.run_id).data.metrics:
            got = steps(run.run_id, key)
            assert len(got) == len(set(got)), f"{run.run_id} {key}: duplicate steps"
            if key.startswith(("reward/", "loss/", "env/", "policy/", "train/")):
                assert got == list(range(1, iterations + 1)), f"{run.run_id} {key}: steps {got}"
    return runs


@contextlib.contextmanager
def tmpfs(path: Path, size: str) -> Iterator[Path]:
    """A small tmpfs mounted at `path` (a disk that can be filled or made read-only); skips the test
    where mounting is not permitted."""
    import pytest

    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({res.stderr.decode().strip()[:200]})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def remount(path: Path, options: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{options}", str(path)], check=True, capture_output=True)


__all__ = ["REPO"]


def run_checkpoint(root: Path, spec_hash: str) -> Path:
    """The checkpoint of the one MLflow run of `spec_hash` under a work folder root (<hash>/<run id>/)."""
    found = sorted(Path(root, spec_hash).glob("*/checkpoint.pt"))
    assert len(found) == 1, f"expected one run folder with a checkpoint under {root}/{spec_hash}: {found}"
    return found[0]
