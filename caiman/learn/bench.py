"""`caiman bench cai`: the share of a training iteration spent on CAI (estimate + dynamics training)."""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

from caiman.catalog import Catalog
from caiman.orchestrate.expand import resolve_single


def bench_cai(
    num_envs: int = 256, iterations: int = 6, task: str = "single_object", nthread: int | None = None
) -> dict:
    """Train CAIMAN for a few iterations at `num_envs` and time its parts inside the same iterations.

    The first iteration is a warm-up (the dynamics buffer fills past its warm-up size there).
    """
    from caiman.learn.trainer import Trainer

    spec = resolve_single(
        Catalog.from_env(),
        task,
        "caiman",
        0,
        "paper",
        {"train.num_envs": num_envs, "train.iterations": iterations + 1},
    )
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(spec, Path(tmp), sink=None, nthread=nthread)
        rows = [trainer._iteration() for _ in range(iterations + 1)][1:]
    shares, totals = [], []
    for m in rows:
        total = m["perf/collect_s"] + m["perf/learn_s"] + m["perf/dynamics_s"]
        shares.append((m["perf/cai_s"] + m["perf/dynamics_s"]) / total)
        totals.append(total)
    return {
        "num_envs": num_envs,
        "iterations": iterations,
        "cai_share": statistics.median(shares),
        "cai_estimate_s": statistics.median(m["perf/cai_s"] for m in rows),
        "dynamics_train_s": statistics.median(m["perf/dynamics_s"] for m in rows),
        "iteration_s": statistics.median(totals),
    }
