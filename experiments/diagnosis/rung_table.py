"""The per-seed table of a diagnosis rung, as in reports/diagnosis/README.md, from the MLflow store
(MLFLOW_TRACKING_URI, as every caiman command):

    python experiments/diagnosis/rung_table.py e1-action [ARM ...]
    python experiments/diagnosis/rung_table.py --cai e7-cai-learned [ARM ...]
    python experiments/diagnosis/rung_table.py --task single_object e6-cai-scale [ARM ...]

Columns: final eval success (finished runs), the deterministic policy's command saturation at the
last evaluation, the mean train saturation over the last 100 iterations, the median learning rate
over the run, the first evaluated iteration at or above 0.5 success, the fraction of training steps
with the object at the target (mean over the run) and the last evaluation's final object-target
distance. With --cai, the CAI signals instead (E7, H6), means over the run's first and last 100
iterations: the rollout's mean r_CAI (cai/mean), the training contact rate (train/contact_rate),
and in the first 100 iterations the CAI reward term against the action-rate term (reward/cai,
reward/action_rate: per-step means, weighted, before dt). ARM names order the rows. --task TASK
keeps one task's runs (a rung whose arms span tasks, such as E6, has one table per task).
"""

from __future__ import annotations

import argparse
import statistics

from caiman.track.query import metric_history
from caiman.track.store import client, retry_locked


def runs(experiment: str) -> list:
    """The experiment's MLflow runs, or exit naming it."""
    c = client()
    exp = retry_locked(c.get_experiment_by_name)(experiment)
    if exp is None:
        raise SystemExit(f"no experiment {experiment!r} in the store")
    return retry_locked(c.search_runs)([exp.experiment_id])


def outcome_row(run) -> tuple:
    rid = run.info.run_id
    succ = metric_history(rid, "eval/success_rate")
    sat = metric_history(rid, "eval/command_saturation")
    tsat = metric_history(rid, "train/command_saturation")["value"].tail(100)
    lr = metric_history(rid, "policy/learning_rate")["value"]
    reached = succ[succ["value"] >= 0.5]["step"]
    at_target = metric_history(rid, "train/success_step")["value"]
    dist = metric_history(rid, "eval/final_distance")["value"]
    done = run.info.status == "FINISHED"
    return (
        "finished"
        if done
        else f"{run.info.status.lower()} at {int(succ['step'].iloc[-1]) if len(succ) else 0}",
        fmt(float(succ["value"].iloc[-1]) if done and len(succ) else None, ".3f"),
        fmt(float(sat["value"].iloc[-1]) if len(sat) else None, ".2f"),
        fmt(float(tsat.mean()) if len(tsat) else None, ".2f"),
        fmt(float(statistics.median(lr)) if len(lr) else None, ".1e"),
        str(int(reached.iloc[0])) if len(reached) else "-",
        fmt(float(at_target.mean()) if len(at_target) else None, ".1e"),
        fmt(float(dist.iloc[-1]) if len(dist) else None, ".2f"),
    )


OUTCOME_COLUMNS = (
    "status | final eval success | eval saturation | train saturation (last 100 it) | median LR "
    "| first eval >= 0.5 | train steps at target | final eval distance (m)"
)


def _mean(run_id: str, key: str, first: bool) -> float | None:
    values = metric_history(run_id, key)["value"]
    part = values.head(100) if first else values.tail(100)
    return float(part.mean()) if len(part) else None


def cai_row(run) -> tuple:
    rid = run.info.run_id
    return (
        run.info.status.lower(),
        fmt(_mean(rid, "cai/mean", True), ".1e"),
        fmt(_mean(rid, "cai/mean", False), ".1e"),
        fmt(_mean(rid, "train/contact_rate", True), ".3f"),
        fmt(_mean(rid, "train/contact_rate", False), ".3f"),
        fmt(_mean(rid, "reward/cai", True), ".1e"),
        fmt(_mean(rid, "reward/action_rate", True), ".1e"),
    )


CAI_COLUMNS = (
    "status | r_CAI (it 0-99) | r_CAI (last 100) | contact rate (it 0-99) | contact rate (last 100) "
    "| CAI reward (it 0-99) | action-rate reward (it 0-99)"
)


def fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(experiment: str, order: list[str], cai: bool = False, task: str | None = None) -> None:
    row, columns = (cai_row, CAI_COLUMNS) if cai else (outcome_row, OUTCOME_COLUMNS)
    table = [
        (r.data.tags["caiman.variant"], int(r.data.tags["caiman.seed"]), row(r))
        for r in runs(experiment)
        if task is None or r.data.tags.get("caiman.task") == task
    ]
    arms = order + sorted({arm for arm, _, _ in table} - set(order))
    print(f"| arm | seed | {columns} |")
    print("|---" * (2 + columns.count("|") + 1) + "|")
    for arm, seed, cells in sorted(table, key=lambda r: (arms.index(r[0]), r[1])):
        print(f"| {arm} | {seed} | {' | '.join(cells)} |")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("experiment")
    parser.add_argument("arms", nargs="*", help="arm names, in row order")
    parser.add_argument("--cai", action="store_true", help="the CAI signals instead of the outcomes")
    parser.add_argument("--task", help="only this task's runs")
    args = parser.parse_args()
    main(args.experiment, args.arms, args.cai, args.task)
