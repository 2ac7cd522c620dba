"""Run many RunSpecs: skip finished ones, resume the rest, N worker processes, retries, a live table.

Each run trains in its own spawned process (a crash or SIGKILL loses that process only). The driver
creates the MLflow experiment once, then workers find-or-create their run by spec hash, so a rerun
after any interruption resumes every unfinished run into the same MLflow run. Each worker reports on
its own pipe: a worker killed in the middle of a message can only break its own channel (with one
shared multiprocessing.Queue it would die holding the queue's lock and hang every later worker).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait

from caiman.spec import RunSpec
from caiman.track.interrupts import INTERRUPTED, held, interrupt

# a worker's exit code when SIGTERM or SIGINT ended it before its own handler was installed
STOP_EXIT_CODES = (-signal.SIGTERM, -signal.SIGINT)


@dataclass
class RunState:
    spec: RunSpec
    status: str = "PENDING"  # PENDING | RUNNING | FINISHED | FAILED | KILLED | SKIPPED | BUSY
    iteration: int = 0
    last_success: float | None = None
    attempts: int = 0
    started: float | None = None
    error: str | None = None
    eta_s: float | None = None
    pace_from: tuple[float, int] | None = None  # (time, iteration) of this attempt's first progress


@dataclass
class SweepResult:
    states: list[RunState] = field(default_factory=list)
    interrupted: bool = False  # the driver got SIGINT/SIGTERM; unfinished runs resume on the next sweep

    @property
    def failed(self) -> list[RunState]:
        return [s for s in self.states if s.status == "FAILED"]

    @property
    def killed(self) -> list[RunState]:
        """Runs a stop signal ended: not failures, each resumes from its checkpoint at the next sweep."""
        return [s for s in self.states if s.status == "KILLED"]

    @property
    def busy(self) -> list[RunState]:
        """Runs another process was training: left to it, not done by this sweep."""
        return [s for s in self.states if s.status == "BUSY"]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for s in self.states:
            out[s.status] = out.get(s.status, 0) + 1
        return out


def threads_per_worker(workers: int, threads: int | None = None) -> int:
    """Physics/torch threads per run: `threads` if given, else this machine's cores split over `workers`."""
    return threads or max(1, (os.cpu_count() or 1) // max(1, workers))


def initial_states(specs: list[RunSpec]) -> list[RunState]:
    """Create the experiments once (here, in the driver) and mark runs already FINISHED as skipped;
    a run already in the store shows its stored iteration and last eval success from the start."""
    from caiman.track.run import PROGRESS_KEY, find_run
    from caiman.track.store import ensure_experiment

    states = [RunState(s) for s in specs]
    exp_ids = {name: ensure_experiment(name) for name in sorted({s.experiment for s in specs})}
    for st in states:
        existing = find_run(exp_ids[st.spec.experiment], st.spec.hash)
        if existing is None:
            continue
        st.last_success = existing.data.metrics.get("eval/success_rate")
        st.iteration = int(existing.data.metrics.get(PROGRESS_KEY, 0))  # a resumed run: not "at 0"
        if existing.info.status == "FINISHED":
            st.status = "SKIPPED"
            st.iteration = st.spec.train.iterations
    return states


def _worker(spec_json: str, nthread: int, conn: Connection, gifs: bool) -> None:
    """Process entry: train one run, report progress and the outcome on its pipe."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ["OMP_NUM_THREADS"] = str(nthread)

    for signum in (signal.SIGTERM, signal.SIGINT):  # Ctrl-C reaches the whole process group
        signal.signal(signum, interrupt)
    _exit_with_driver()
    from caiman.orchestrate.execute import LAST_SUCCESS_KEY, execute

    spec = RunSpec.model_validate_json(spec_json)

    def progress(it: int, metrics: dict[str, float]) -> None:
        with contextlib.suppress(OSError):  # a dead driver: the watch thread stops this worker next
            conn.send(
                ("progress", spec.hash, it, metrics.get("eval/success_rate", metrics.get(LAST_SUCCESS_KEY)))
            )

    try:
        outcome = execute(spec, nthread=nthread, progress=progress, gifs=gifs)
        message = ("done", spec.hash, outcome.status, outcome.final_success, outcome.error)
    except KeyboardInterrupt:
        message = ("done", spec.hash, "KILLED", None, INTERRUPTED)
    except Exception as exc:  # outside training (store, registry, bad input): report it, not an exit code
        traceback.print_exc()
        message = ("done", spec.hash, "FAILED", None, f"{type(exc).__name__}: {exc}")
    with contextlib.suppress(OSError):  # a driver that died hears nothing; its run is marked already
        conn.send(message)


def _exit_with_driver() -> None:
    """Stop this worker like a SIGTERM when its driver dies (even by SIGKILL): the run is marked
    KILLED "interrupted" and resumes at the next sweep, instead of training on unseen as an orphan."""
    parent = mp.parent_process()
    if parent is None:
        return

    def watch() -> None:
        wait([parent.sentinel])
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="caiman-driver-watch", daemon=True).start()


def mark_lost(spec: RunSpec, reason: str, status: str = "FAILED") -> str | None:
    """A worker died without a word (SIGKILL, OOM, segfault): record its MLflow run FAILED (KILLED for
    one the driver stopped), unless the run got to FINISHED first or another process holds its lock
    (it took the run over: "RUNNING"). Returns the run's status in the store (None when it has no run)."""
    from caiman.orchestrate.execute import run_lock_path
    from caiman.orchestrate.runlock import RunBusyError, run_lock
    from caiman.track.run import find_run
    from caiman.track.store import client, ensure_experiment, retry_locked

    try:
        exp_id = ensure_experiment(spec.experiment)
        with run_lock(run_lock_path(spec.hash, exp_id), best_effort=True):
            run = find_run(exp_id, spec.hash)
            if run is None:
                return None
            if run.info.status == "RUNNING":
                c = client()
                with held():
                    retry_locked(c.set_tag)(run.info.run_id, "caiman.error", reason[:5000])
                    retry_locked(c.set_terminated)(run.info.run_id, status)
                return status
            return run.info.status
    except RunBusyError:
        return "RUNNING"
    except Exception:  # the store itself may be what failed; the sweep's own record stands
        return None


def run_local(
    specs: list[RunSpec],
    workers: int = 1,
    retries: int = 0,
    gifs: bool = True,
    on_update: Callable[[list[RunState]], None] | None = None,
    threads: int | None = None,
) -> SweepResult:
    """Run `specs` in up to `workers` processes of `threads` threads each (default: the cores split
    over them); a FAILED run is retried up to `retries` times, a KILLED one (a stop signal) is not."""
    states = initial_states(specs)
    by_hash = {s.spec.hash: s for s in states}
    ctx = mp.get_context("spawn")
    nthread = threads_per_worker(workers, threads)
    procs: dict[str, mp.Process] = {}
    conns: dict[str, Connection] = {}
    todo = [s for s in states if s.status == "PENDING"]
    try:
        while todo or procs:
            while todo and len(procs) < workers:
                st = todo.pop(0)
                st.status, st.attempts, st.started, st.error = "RUNNING", st.attempts + 1, time.time(), None
                st.pace_from, st.eta_s = None, None
                receive, send = ctx.Pipe(duplex=False)
                p = ctx.Process(
                    target=_worker, args=(st.spec.model_dump_json(), nthread, send, gifs), daemon=False
                )
                p.start()
                send.close()  # the worker holds the only writing end: its exit reads as end of file
                procs[st.spec.hash], conns[st.spec.hash] = p, receive
            _drain(conns, by_hash, timeout=0.5)
            for h, p in list(procs.items()):
                if p.is_alive():
                    continue
                p.join()
                _drain({h: conns[h]}, by_hash, timeout=0.2)
                conns.pop(h).close()
                st = by_hash[h]
                del procs[h]
                if st.status == "RUNNING":  # died without reporting (SIGKILL, segfault, OOM, or a
                    # stop signal before its handler was installed: KILLED)
                    stopped = p.exitcode in STOP_EXIT_CODES
                    st.status = "KILLED" if stopped else "FAILED"
                    st.error = INTERRUPTED if stopped else f"worker exited with code {p.exitcode}"
                    if mark_lost(st.spec, st.error, status=st.status) == "FINISHED":  # after finishing
                        st.status, st.error, st.iteration = "FINISHED", None, st.spec.train.iterations
                if st.status == "FAILED" and st.attempts <= retries:
                    st.status = "PENDING"
                    todo.append(st)
            if on_update:
                on_update(states)
    except KeyboardInterrupt:  # SIGINT, or SIGTERM turned into one by the CLI: stop the workers cleanly
        _stop(procs, conns, by_hash)
        return SweepResult(states, interrupted=True)
    return SweepResult(states)


def _stop(
    procs: dict[str, mp.Process],
    conns: dict[str, Connection],
    by_hash: dict[str, RunState],
    grace_s: float = 30.0,
) -> None:
    """SIGTERM every worker (each records its run KILLED "interrupted" and exits), SIGKILL stragglers."""
    for p in procs.values():
        p.terminate()
    deadline = time.time() + grace_s
    for p in procs.values():
        p.join(timeout=max(0.1, deadline - time.time()))
    for p in procs.values():
        if p.is_alive():
            p.kill()
            p.join()
    with contextlib.suppress(Exception):
        _drain(conns, by_hash, timeout=0.5)
    for h, p in procs.items():
        st = by_hash[h]
        if st.status == "RUNNING":  # stopped before it could report
            st.status, st.error = "KILLED", INTERRUPTED
            if p.exitcode is not None and p.exitcode < 0:
                mark_lost(st.spec, INTERRUPTED, status="KILLED")


def _drain(conns: dict[str, Connection], by_hash: dict[str, RunState], timeout: float) -> None:
    """Apply every message the workers' pipes hold, waiting up to `timeout` for the first ones."""
    open_conns = dict(conns)
    deadline = time.time() + timeout
    while open_conns:
        ready = wait(list(open_conns.values()), timeout=max(0.0, deadline - time.time()))
        if not ready:
            return
        for conn in ready:
            try:
                msg = conn.recv()
            except (EOFError, OSError):  # the worker exited (or died mid-message): nothing more comes
                open_conns = {h: c for h, c in open_conns.items() if c is not conn}
                continue
            _apply(msg, by_hash)


def _apply(msg: tuple, by_hash: dict[str, RunState]) -> None:
    """One worker message (progress or done) into its run's state."""
    kind, h = msg[0], msg[1]
    st = by_hash.get(h)
    if st is None:
        return
    if kind == "progress":
        st.iteration = msg[2]
        if msg[3] is not None:
            st.last_success = msg[3]
        now = time.time()
        # the pace of this attempt only: a resumed run's earlier iterations took none of its time
        if st.pace_from is None:
            st.pace_from = (now, st.iteration)
        t0, it0 = st.pace_from
        done = st.iteration - it0
        st.eta_s = None if done <= 0 else (now - t0) / done * (st.spec.train.iterations - st.iteration)
    elif kind == "done":
        st.status, st.error = msg[2], msg[4]
        if msg[3] is not None:
            st.last_success = msg[3]
        if st.status == "FINISHED":
            st.iteration = st.spec.train.iterations
