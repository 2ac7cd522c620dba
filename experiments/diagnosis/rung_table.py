"""The per-seed table of a diagnosis rung, as in reports/diagnosis/README.md, from the MLflow store
(MLFLOW_TRACKING_URI, as every caiman command):

    python experiments/diagnosis/rung_table.py e1-action [ARM ...]

Columns: final eval success (finished runs), the deterministic policy's command saturation at the
last evaluation, the mean train saturation over the last 100 iterations, the median learning rate
over the run, the first evaluated iteration at or above 0.5 success, the fraction of training steps
with the object at the target (mean over the run) and the last evaluation's final object-target
distance. ARM names order the rows.
"""

from __future__ import annotations

import statistics
import sys

from caiman.track.query import metric_history
from caiman.track.store import client, retry_locked


def rows(experiment: str) -> list[tuple]:
    c = client()
    exp = retry_locked(c.get_experiment_by_name)(experiment)
    if exp is None:
        raise SystemExit(f"no experiment {experiment!r} in the store")
    out = []
    for run in retry_locked(c.search_runs)([exp.experiment_id]):
        rid, tags = run.info.run_id, run.data.tags
        succ = metric_history(rid, "eval/success_rate")
        sat = metric_history(rid, "eval/command_saturation")
        tsat = metric_history(rid, "train/command_saturation")["value"].tail(100)
        lr = metric_history(rid, "policy/learning_rate")["value"]
        reached = succ[succ["value"] >= 0.5]["step"]
        at_target = metric_history(rid, "train/success_step")["value"]
        dist = metric_history(rid, "eval/final_distance")["value"]
        out.append(
            (
                tags["caiman.variant"],
                int(tags["caiman.seed"]),
                run.info.status,
                int(succ["step"].iloc[-1]) if len(succ) else 0,
                float(succ["value"].iloc[-1]) if len(succ) else None,
                float(sat["value"].iloc[-1]) if len(sat) else None,
                float(tsat.mean()) if len(tsat) else None,
                float(statistics.median(lr)) if len(lr) else None,
                int(reached.iloc[0]) if len(reached) else None,
                float(at_target.mean()) if len(at_target) else None,
                float(dist.iloc[-1]) if len(dist) else None,
            )
        )
    return out


def fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(experiment: str, order: list[str]) -> None:
    table = rows(experiment)
    arms = order + sorted({r[0] for r in table} - set(order))
    print(
        "| arm | seed | status | final eval success | eval saturation | train saturation (last 100 it) "
        "| median LR | first eval >= 0.5 | train steps at target | final eval distance (m) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for arm, seed, status, it, succ, sat, tsat, lr, first, at_target, dist in sorted(
        table, key=lambda r: (arms.index(r[0]), r[1])
    ):
        done = status == "FINISHED"
        state = "finished" if done else f"{status.lower()} at {it}"
        print(
            f"| {arm} | {seed} | {state} | {fmt(succ, '.3f') if done else '-'} | {fmt(sat, '.2f')} | "
            f"{fmt(tsat, '.2f')} | {fmt(lr, '.1e')} | {first if first is not None else '-'} | "
            f"{fmt(at_target, '.1e')} | {fmt(dist, '.2f')} |"
        )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
