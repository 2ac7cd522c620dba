"""A checkpoint written by an older caiman resumes: the resumed run logs the metric rows the older
code's uninterrupted run logged (perf/* wall times excepted), bit for bit on the CPU that wrote them.

tests/data/checkpoint-d458391/ holds checkpoint.pt (a 4-iteration smoke run of single_object/caiman
stopped after its iteration-2 checkpoint) and rows.json (the same run uninterrupted), both written
by the code of commit d458391 (before the import-cycle refactor) with `python -m
tests.test_resume_old_checkpoint FOLDER`. CAIMAN_OLD_CHECKPOINT points the test at another folder.
The spec pins the design fields whose defaults may change (the action bound, the initial std), so
the run stays the one the reference recorded.

"Bit for bit" holds on a CPU like the one that wrote the reference. torch's float32 kernels round
differently on other CPUs (on an AVX2-only AMD EPYC, 2026-12-18, where the reference's exact rows
failed, the resumed rows differ by at most 4e-6 relative, a straight run by 6e-5), so the rows are
compared within 1e-4 relative. A broken resume is far outside that: with the checkpoint's torch RNG
state replaced, 17 metrics of the two resumed iterations miss it (CAI and the losses, by 0.1-4 %).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
from pathlib import Path

OLD = Path(os.environ.get("CAIMAN_OLD_CHECKPOINT", Path(__file__).parent / "data" / "checkpoint-d458391"))
SETS = {
    "train.iterations": 4,
    "train.checkpoint_interval": 2,
    "train.eval_interval": 2,
    "train.num_envs": 8,
    "train.action.bound": "clip",
    "train.ppo.init_noise_std": 1.0,
}


class Rows:
    """A MetricSink that keeps the rows in memory; `last` is the highest step it already holds."""

    def __init__(self, last: int = -1):
        self.rows: list = []
        self.last = last

    def last_step(self) -> int:
        return self.last

    def log_metrics(self, rows) -> None:
        self.rows += rows

    def log_checkpoint(self, path, iteration) -> None:
        pass

    def log_eval(self, iteration, result, trainer) -> None:  # the older trainer's sink call
        pass


def _spec():
    from caiman.catalog import Catalog
    from caiman.orchestrate.expand import resolve_single

    return resolve_single(Catalog([]), "single_object", "caiman", 0, "smoke", SETS)


RTOL, ATOL = 1e-4, 1e-9


def assert_rows_match(rows: list, reference: list) -> None:
    """The same iterations and metric names as the reference, every value within RTOL (float32
    rounding of another CPU's kernels; see the module docstring)."""
    assert [it for it, _ in rows] == [it for it, _ in reference]
    off = [
        (it, k, m[k], ref[k])
        for (it, m), (_, ref) in zip(rows, reference, strict=True)
        for k in sorted(set(m) | set(ref))
        if k not in m or k not in ref or abs(m[k] - ref[k]) > RTOL * abs(ref[k]) + ATOL
    ]
    assert not off, f"{len(off)} metrics differ (iteration, name, got, reference): {off[:5]}"


def _clean(rows) -> list:
    """Rows as JSON reads them back, without the wall-clock metrics."""
    kept = [[it, {k: v for k, v in sorted(m.items()) if not k.startswith("perf/")}] for it, m in rows]
    return json.loads(json.dumps(kept))


class _Stop(Exception):
    pass


def write_reference(folder: Path) -> None:
    """checkpoint.pt (stopped after iteration 2's checkpoint) and rows.json (uninterrupted) in `folder`."""
    from caiman.learn.trainer import Trainer

    spec = _spec()
    full = Rows()
    Trainer(spec, folder / "full", sink=full, nthread=1).train()

    def stop(it, metrics):
        if it == 3:
            raise _Stop

    with contextlib.suppress(_Stop):
        Trainer(spec, folder / "crashed", sink=None, nthread=1, progress=stop).train()
    shutil.copy(folder / "crashed" / "checkpoint.pt", folder / "checkpoint.pt")
    (folder / "rows.json").write_text(json.dumps({"hash": spec.hash, "rows": _clean(full.rows)}))


def test_an_older_checkpoint_resumes_to_the_rows_it_logged(tmp_path: Path, one_torch_thread) -> None:
    from caiman.learn.trainer import Trainer

    reference = json.loads((OLD / "rows.json").read_text())
    spec = _spec()
    assert spec.hash == reference["hash"]  # the same RunSpec as then
    work = tmp_path / "run"
    work.mkdir()
    shutil.copy(OLD / "checkpoint.pt", work / "checkpoint.pt")
    resumed = Rows(last=2)  # the store holds iterations 0..2, as the checkpoint's flush left it
    Trainer(spec, work, sink=resumed, nthread=1).train()
    assert_rows_match(_clean(resumed.rows), [r for r in reference["rows"] if r[0] > 2])
    full = Rows()
    Trainer(spec, tmp_path / "full", sink=full, nthread=1).train()
    assert_rows_match(_clean(full.rows), reference["rows"])


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    write_reference(out)
