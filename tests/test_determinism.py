"""A seed fixes a run: the same RunSpec trained twice (separate processes, separate stores, one and
two threads) logs identical metric histories; another seed logs different ones. Wall-clock metrics
(perf/*) excepted."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from .tracking import TIMING_PREFIX, caiman_cmd, migrated_db


def _train(folder: Path, seed: int, threads: int = 1) -> subprocess.Popen:
    folder.mkdir()
    (folder / "mlflow.db").write_bytes(migrated_db().read_bytes())
    env = {
        **os.environ,
        "MLFLOW_TRACKING_URI": f"sqlite:///{folder / 'mlflow.db'}",
        "CAIMAN_WORKDIR": str(folder / "runs"),
        "CAIMAN_EVAL_GIFS": "0",
        "OMP_WAIT_POLICY": "PASSIVE",
    }
    cmd = caiman_cmd(
        "run", "--task", "single_object", "--method", "caiman", "--profile", "smoke",
        "--seed", str(seed), "--threads", str(threads),
    )  # fmt: skip
    return subprocess.Popen(
        cmd, cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _histories(folder: Path) -> dict[str, list[tuple[int, float]]]:
    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=f"sqlite:///{folder / 'mlflow.db'}")
    (exp,) = [e for e in c.search_experiments() if e.name != "Default"]
    (run,) = c.search_runs([exp.experiment_id])
    return {
        key: sorted((m.step, m.value) for m in c.get_metric_history(run.info.run_id, key))
        for key in run.data.metrics
        if not key.startswith(TIMING_PREFIX)
    }


def test_same_spec_same_histories_other_seed_differs(tmp_path: Path) -> None:
    # b on two threads: a sweep's thread count (--workers, --threads) and a resume on another one
    # must not change a run
    runs = (("a", 0, 1), ("b", 0, 2), ("c", 1, 1))
    procs = {name: _train(tmp_path / name, seed, threads) for name, seed, threads in runs}
    for name, proc in procs.items():
        out, _ = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"{name}: {out}"
    a, b, c = (_histories(tmp_path / n) for n in "abc")
    assert len(a) > 15 and "cai/mean" in a and "loss/value" in a
    assert a == b  # every metric, every step, bit for bit
    differing = [k for k in a if a[k] != c.get(k)]
    assert "reward/total" in differing and "loss/value" in differing and "cai/mean" in differing
