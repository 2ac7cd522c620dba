"""A stop signal never lands inside a store call: an interrupted sqlite transaction can leave the
database write-locked, so the interrupted run's own KILLED mark (and every other writer) waits out
sqlite's 20 s busy timeout again and again. Before caiman.track.interrupts, two writers SIGTERMed
together hung in 10 of 12 trials."""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from caiman.track.interrupts import guarded, held, interrupt

WRITER = """
import signal, sys, time
from mlflow.entities import Metric
from caiman.track.interrupts import interrupt
from caiman.track.store import client, ensure_experiment, retry_locked
signal.signal(signal.SIGTERM, interrupt)
c = client()
for stop in range(2):  # two stops per writer: one process start-up serves both
    run = retry_locked(c.create_run)(ensure_experiment("writers")).info.run_id
    print("ready", flush=True)
    sys.stdin.readline()  # both writers start their loops together: neither starves the other's start-up
    try:
        i = 0
        while True:
            i += 1
            retry_locked(c.log_batch)(run, metrics=[Metric(f"m{k}", float(i), 0, i) for k in range(20)])
            retry_locked(c.set_tag)(run, "it", str(i))
            time.sleep(0.005)  # a trainer writes once per iteration; a tight loop would starve the other writer
    except KeyboardInterrupt:
        retry_locked(c.set_tag)(run, "caiman.error", "interrupted")
        retry_locked(c.set_terminated)(run, "KILLED")
        print("marked", flush=True)
"""


def test_an_interrupt_during_a_store_call_waits_for_it_to_return() -> None:
    done = []

    def call() -> str:
        interrupt()  # as if the signal arrived mid-call
        done.append(True)
        return "ok"

    with pytest.raises(KeyboardInterrupt):
        guarded(call)
    assert done == [True]
    assert guarded(lambda: 1) == 1  # the pending interrupt was used up
    with pytest.raises(KeyboardInterrupt):
        interrupt()  # outside a store call: at once


def test_a_held_pair_of_store_calls_is_not_split_by_an_interrupt() -> None:
    calls: list[int] = []
    with pytest.raises(KeyboardInterrupt), held():  # as RunTracker.fail holds its tag and its status
        guarded(calls.append, 1)
        interrupt()
        guarded(calls.append, 2)
    assert calls == [1, 2]


def test_store_calls_on_other_threads_do_not_hold_interrupts() -> None:
    seen: list[BaseException] = []

    def worker() -> None:
        try:
            guarded(interrupt)  # interrupt() off the main thread raises at once: nothing is held
        except BaseException as exc:
            seen.append(exc)

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert len(seen) == 1 and isinstance(seen[0], KeyboardInterrupt)
    assert guarded(lambda: 2) == 2


class _Lines:
    """A process's stdout lines as they come, with a timeout (select() on the pipe would miss a line
    already in the reader's buffer, as when "marked" and "ready" arrive in one read)."""

    def __init__(self, proc: subprocess.Popen):
        self.queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            self.queue.put(line.strip())

    def next(self, timeout: float) -> str:
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return "(nothing)"


def test_two_writers_stopped_together_mark_their_runs_at_once(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    monkeypatch.chdir(tmp_path)
    from caiman.track.store import client

    client()  # create the tables once, before the writers race
    writers = [
        subprocess.Popen(
            [sys.executable, "-c", WRITER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    lines = [_Lines(w) for w in writers]
    try:
        for delay in (0.3, 0.7):  # stopped at two moments of their write loops
            assert [out.next(120) for out in lines] == ["ready", "ready"]
            for w in writers:
                w.stdin.write("go\n")
                w.stdin.flush()
            time.sleep(delay)
            for w in writers:
                w.send_signal(signal.SIGTERM)
            # a write lock left held costs 20 s per attempt; a clean stop takes well under a second
            assert [out.next(10) for out in lines] == ["marked", "marked"], delay
        for w in writers:
            w.stdin.close()
            w.wait(timeout=30)
        errs = [w.stderr.read() for w in writers]
    finally:
        for w in writers:
            if w.poll() is None:
                w.kill()
                w.wait()
    assert [w.returncode for w in writers] == [0, 0], errs
    assert not any("locked" in err for err in errs), errs
