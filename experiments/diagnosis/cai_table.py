"""Per-seed CAI signals of a diagnosis rung, from the MLflow store (MLFLOW_TRACKING_URI, as every
caiman command): did the bonus appear early, and did it beat the action-rate penalty (E7, H6)?

    python experiments/diagnosis/cai_table.py e7-cai-learned [ARM ...]

Columns (means over the run's first 100 and last 100 iterations): the mean r_CAI of the rollout
(cai/mean), the training contact rate (train/contact_rate), and in the first 100 iterations the
CAI reward term against the action-rate term (reward/cai, reward/action_rate: per-step means,
weighted, before dt). ARM names order the rows.
"""

from __future__ import annotations

import sys

from caiman.track.query import metric_history
from caiman.track.store import client, retry_locked


def _mean(run_id: str, key: str, first: bool) -> float | None:
    values = metric_history(run_id, key)["value"]
    part = values.head(100) if first else values.tail(100)
    return float(part.mean()) if len(part) else None


def rows(experiment: str) -> list[tuple]:
    c = client()
    exp = retry_locked(c.get_experiment_by_name)(experiment)
    if exp is None:
        raise SystemExit(f"no experiment {experiment!r} in the store")
    out = []
    for run in retry_locked(c.search_runs)([exp.experiment_id]):
        rid, tags = run.info.run_id, run.data.tags
        out.append(
            (
                tags["caiman.variant"],
                int(tags["caiman.seed"]),
                run.info.status,
                _mean(rid, "cai/mean", True),
                _mean(rid, "cai/mean", False),
                _mean(rid, "train/contact_rate", True),
                _mean(rid, "train/contact_rate", False),
                _mean(rid, "reward/cai", True),
                _mean(rid, "reward/action_rate", True),
            )
        )
    return out


def fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(experiment: str, order: list[str]) -> None:
    table = rows(experiment)
    arms = order + sorted({r[0] for r in table} - set(order))
    print(
        "| arm | seed | status | r_CAI (it 0-99) | r_CAI (last 100) | contact rate (it 0-99) "
        "| contact rate (last 100) | CAI reward (it 0-99) | action-rate reward (it 0-99) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for arm, seed, status, c0, c1, k0, k1, rc, ra in sorted(table, key=lambda r: (arms.index(r[0]), r[1])):
        print(
            f"| {arm} | {seed} | {status.lower()} | {fmt(c0, '.1e')} | {fmt(c1, '.1e')} | {fmt(k0, '.3f')} | "
            f"{fmt(k1, '.3f')} | {fmt(rc, '.1e')} | {fmt(ra, '.1e')} |"
        )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
