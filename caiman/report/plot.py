"""`caiman plot RUN...`: a few tracked runs' metric histories side by side, one panel per metric,
written as one PNG. For quick looks at single runs; experiment-wide statistics are `caiman report`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from caiman.errors import SpecError

DEFAULT_METRICS = ("eval/success_rate", "cai/mean")


@dataclass
class PlottedRun:
    """One run in the plot: its id, its legend label and the points drawn per metric."""

    run_id: str
    label: str
    points: dict[str, int]


def run_label(run) -> str:
    """task/variant/seed from the run's caiman tags (the variant is the method's name unless a group
    names it), else the MLflow run name."""
    tags = run.data.tags
    variant = tags.get("caiman.variant") or tags.get("caiman.method")
    parts = [tags.get("caiman.task"), variant, tags.get("caiman.seed")]
    if all(parts):
        return f"{parts[0]}/{parts[1]}/s{parts[2]}"
    return run.info.run_name or run.info.run_id[:8]


def smoothed(steps: np.ndarray, values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over the last `window` iterations (steps s - window < step <= s): a metric
    logged every iteration is averaged, one evaluated every 100 iterations is left as it is."""
    if window <= 1 or len(values) == 0:
        return values
    csum = np.concatenate([[0.0], np.cumsum(values.astype(float))])
    hi = np.arange(1, len(values) + 1)
    lo = np.searchsorted(steps, steps - window, side="right")
    return (csum[hi] - csum[lo]) / (hi - lo)


def collect_histories(
    refs: list[str], metrics: list[str], required: bool = True
) -> list[tuple[PlottedRun, dict[str, pd.DataFrame]]]:
    """Each RUN's (step, value) history per metric; with `required`, a metric no run logged is a
    SpecError listing the metrics the first run has."""
    from caiman.track.lookup import find_tracked_run
    from caiman.track.query import metric_history
    from caiman.track.store import store_exists, tracking_uri

    if not store_exists():
        raise SpecError("RUN", f"no store at {tracking_uri()}: nothing to plot (train a run first)")
    runs = [find_tracked_run(ref) for ref in refs]
    out = []
    for run in runs:
        frames = {m: metric_history(run.info.run_id, m) for m in metrics}
        points = {m: len(f) for m, f in frames.items()}
        out.append((PlottedRun(run.info.run_id, run_label(run), points), frames))
    for m in metrics if required else ():
        if not any(p.points[m] for p, _ in out):
            known = ", ".join(sorted(runs[0].data.metrics)[:40])
            raise SpecError("--metric", f"no run has metric {m!r}; the first run logs: {known}")
    return out


def draw(
    histories: list[tuple[PlottedRun, dict[str, pd.DataFrame]]], metrics: list[str], smooth: int
) -> Figure:
    """One panel per metric (rows), one line per run, steps = training iterations."""
    fig = Figure(figsize=(7.0, 2.6 * len(metrics)), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(metrics), 1, squeeze=False)[:, 0]
    for ax, m in zip(axes, metrics, strict=True):
        for run, frames in histories:
            f = frames[m]
            if f.empty:
                continue
            marker = "o" if len(f) <= 30 else None
            ax.plot(
                f["step"],
                smoothed(f["step"].to_numpy(), f["value"].to_numpy(), smooth),
                marker=marker,
                ms=3,
                label=run.label,
            )
        ax.set_ylabel(m)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("iteration")
    axes[0].legend(fontsize=8, loc="best")
    title = f"trailing mean over {smooth} iterations" if smooth > 1 else "raw values"
    axes[0].set_title(f"{len(histories)} run(s), {title}", fontsize=9)
    fig.tight_layout()
    return fig


def plot_runs(refs: list[str], metrics: list[str], out: Path, smooth: int = 1) -> list[PlottedRun]:
    """Write `out` (.png) with `metrics` of the runs `refs` name (spec hash, run id, models:/...)."""
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise SpecError("--out", f"expected a .png file, got {out}")
    if smooth < 1:
        raise SpecError("--smooth", f"expected a window of >= 1 iterations, got {smooth}")
    if not refs:
        raise SpecError("RUN", "name at least one run")
    if metrics:
        metrics = list(dict.fromkeys(metrics))
        histories = collect_histories(refs, metrics)
    else:  # the defaults that some run logs (cai/mean exists for CAI methods only)
        histories = collect_histories(refs, list(DEFAULT_METRICS), required=False)
        metrics = [m for m in DEFAULT_METRICS if any(run.points[m] for run, _ in histories)]
        if not metrics:
            raise SpecError("RUN", "none of the runs has logged eval/success_rate yet")
        histories = [(run, {m: f[m] for m in metrics}) for run, f in histories]
        for run, _ in histories:
            run.points = {m: run.points[m] for m in metrics}
    fig = draw(histories, metrics, smooth)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return [run for run, _ in histories]
