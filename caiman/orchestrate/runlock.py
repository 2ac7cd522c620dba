"""One process trains a run at a time: an exclusive lock on a file in the run's work folder.

Two sweeps (or a sweep and a `caiman run`) that reach the same unfinished run would otherwise both
resume it into one MLflow run and one checkpoint. The lock is an flock(2) on `<workdir>/run.lock`,
held for the whole training and dropped by the kernel when its process ends, however it ends; the
file keeps the holder's pid and host, so `caiman status` can tell a run whose process is gone (the
store still says RUNNING) from one that trains.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

LOCK_FILE = "run.lock"


@dataclass(frozen=True)
class Holder:
    pid: int
    host: str

    def __str__(self) -> str:
        return f"pid {self.pid} on {self.host}"


class RunBusyError(RuntimeError):
    """The run's lock is held by another process."""

    def __init__(self, path: Path, holder: Holder | None) -> None:
        who = str(holder) if holder else "another process"
        super().__init__(f"being trained by {who} (lock {path}): left to it")
        self.path, self.holder = path, holder


def holder(workdir: Path) -> Holder | None:
    """The pid and host last written into the run's lock file (None without a readable one)."""
    try:
        pid, host = (workdir / LOCK_FILE).read_text().split()
        return Holder(int(pid), host)
    except (OSError, ValueError):
        return None


def gone(workdir: Path) -> bool:
    """True when the run's lock file names a process of this host that no longer exists: nothing
    trains the run here, whatever the store says. False when it cannot tell (no lock file, another
    host, or the process is alive)."""
    h = holder(workdir)
    if h is None or h.host != socket.gethostname():
        return False
    try:
        os.kill(h.pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        return False
    return _zombie(h.pid)


def _zombie(pid: int) -> bool:
    """A process that has exited but was not reaped yet (an orphan where init does not reap)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


@contextlib.contextmanager
def run_lock(workdir: Path) -> Iterator[None]:
    """Hold the run's lock while the block runs; RunBusyError at once if another process holds it."""
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunBusyError(path, holder(workdir)) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        yield
    finally:
        os.close(fd)  # drops the lock; the file stays (removing it would race a process opening it)
