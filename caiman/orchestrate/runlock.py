"""One process trains a run at a time: an exclusive lock per (experiment, spec hash).

Two sweeps (or a sweep and a `caiman run`) that reach the same unfinished run would otherwise both
resume it into one MLflow run and one checkpoint, or both create a run for it. The lock is an
flock(2) on a file under the work folder root (caiman.orchestrate.execute.run_lock_path), held from
before the run is looked up until its training ends, and dropped by the kernel when its process
ends, however it ends. The holder (pid and host) is written into the file, for the message a second
process gets, and into the run's `caiman.holder` tag (caiman.track.run.HOLDER_TAG), so `caiman status` can tell a run whose process
is gone (the store still says RUNNING) from one that trains.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Holder:
    pid: int
    host: str

    def __str__(self) -> str:
        return f"{self.pid}@{self.host}"

    @classmethod
    def this_process(cls) -> Holder:
        return cls(os.getpid(), socket.gethostname())

    @classmethod
    def parse(cls, text: object) -> Holder | None:
        """A holder from its `pid@host` form (None for anything else: a run without the tag reads
        as None or NaN from a table)."""
        if not isinstance(text, str):
            return None
        pid, _, host = text.strip().partition("@")
        return cls(int(pid), host) if pid.isdigit() and host else None

    def describe(self) -> str:
        return f"pid {self.pid} on {self.host}"


class RunBusyError(RuntimeError):
    """The run's lock is held by another process."""

    def __init__(self, path: Path, holder: Holder | None) -> None:
        who = holder.describe() if holder else "another process"
        super().__init__(f"being trained by {who} (lock {path}): left to it")
        self.path, self.holder = path, holder


def gone(holder: Holder) -> bool:
    """True when `holder` is a process of this host that no longer runs (exited, or exited and not
    reaped); False when it cannot tell (another host) or the process is alive."""
    if holder.host != socket.gethostname():
        return False
    try:
        os.kill(holder.pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        return False
    return _zombie(holder.pid)


def _zombie(pid: int) -> bool:
    """A process that has exited but was not reaped yet (an orphan where init does not reap)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


@contextlib.contextmanager
def run_lock(path: Path, best_effort: bool = False) -> Iterator[None]:
    """Hold the lock file `path` while the block runs; RunBusyError at once if another process holds
    it. With `best_effort`, a lock file that cannot be made (a full or read-only disk) runs the block
    without the lock instead of raising the OSError."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        if not best_effort:
            raise
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunBusyError(path, _written_holder(path)) from None
        with contextlib.suppress(OSError):  # who holds it is for messages only: a full disk may refuse it
            os.ftruncate(fd, 0)
            os.write(fd, f"{Holder.this_process()}\n".encode())
        yield
    finally:
        os.close(fd)  # drops the lock; the file stays (removing it would race a process opening it)


def _written_holder(path: Path) -> Holder | None:
    try:
        return Holder.parse(path.read_text())
    except OSError:
        return None
