"""The sweep's live view: a run table (run, status, iteration, last success, ETA) and a total bar.

Off a terminal (a sweep under nohup, its output in a log file) rich draws only the final table, so
each change of a run's status is also written as one timestamped line, flushed at once.
"""

from __future__ import annotations

import time

from rich.console import Console, Group
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from caiman.spec import RunSpec


class LiveTable:
    """Context manager; `update(states)` redraws (at most every half second)."""

    def __init__(self, console: Console, specs: list[RunSpec]):
        self.console = console
        self.total = sum(s.train.iterations for s in specs)
        self.progress = Progress(
            TextColumn("total"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
            console=console,
        )
        self.job = self.progress.add_task("total", total=self.total)
        self.live = Live(console=console, refresh_per_second=2, transient=False)
        self._last = 0.0
        self._status: dict[str, str] = {}

    def __enter__(self) -> LiveTable:
        self.live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.live.__exit__(*exc)
        if not self.console.is_terminal:
            self.console.line()  # rich leaves a non-terminal's last line open

    def _log_changes(self, states) -> None:
        wrote = False
        for st in states:
            if self._status.get(st.spec.hash) == st.status:
                continue
            self._status[st.spec.hash] = st.status
            success = "" if st.last_success is None else f", last success {st.last_success:.3f}"
            stamp = time.strftime("%Y-%m-%d %H:%M:%S")
            self.console.print(
                f"{stamp} {st.spec.run_name} [{st.spec.hash}] {st.status} at "
                f"{st.iteration}/{st.spec.train.iterations}{success}",
                markup=False,  # "[hash]" is not a style
                highlight=False,
                soft_wrap=True,
            )
            wrote = True
        if wrote:
            self.console.file.flush()

    def update(self, states, force: bool = False) -> None:
        if not self.console.is_terminal:
            self._log_changes(states)
        now = time.time()
        if not force and now - self._last < 0.5:
            return
        self._last = now
        table = Table(show_edge=False)
        for col in ("run", "hash", "status", "iteration", "last success", "ETA"):
            table.add_column(col)
        for st in states:
            eta = (
                "-"
                if st.eta_s is None or st.status != "RUNNING"
                else f"{int(st.eta_s // 60)}m{int(st.eta_s % 60):02d}s"
            )
            success = "-" if st.last_success is None else f"{st.last_success:.2f}"
            table.add_row(
                st.spec.run_name,
                st.spec.hash,
                st.status,
                f"{st.iteration}/{st.spec.train.iterations}",
                success,
                eta,
            )
        self.progress.update(
            self.job, completed=sum(min(st.iteration, st.spec.train.iterations) for st in states)
        )
        self.live.update(Group(table, self.progress))
