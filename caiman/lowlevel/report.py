"""`caiman lowlevel report`: a registered LL policy as a committable folder.

It writes the policy itself (policy.pt and the spec.json it was trained with, so that
CAIMAN_LOWLEVEL_POLICY can point at the folder's policy.pt on a machine without the store), the
training run's metric history (history.csv), its learning curves (curves.png/.pdf), a fresh
evaluation (eval.json, caiman.lowlevel.evaluate) and a README.md with the figures beside the
issue's targets.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import pandas as pd

from caiman.lowlevel.evaluate import AXES, LowLevelEval, evaluate_lowlevel
from caiman.lowlevel.spec import LowLevelSpec

# Targets of a usable gait (issue 7): tracking RMS per axis and the fall rate over 20 s episodes.
TARGETS = {"vx": 0.15, "vy": 0.15, "wz": 0.25, "fall_rate": 0.01}
CURVE_KEYS = {
    "tracking RMS (training; dashed: evaluation)": [f"tracking/rms_{a}" for a in AXES],
    "episode fall rate (training)": ["episode/fall_rate"],
    "reward per step": ["reward/total"],
}


@dataclass(frozen=True)
class TrainingRun:
    """What the report says about the run that trained the policy."""

    run_id: str
    version: str
    iterations: int
    compute_s: float  # sum of the iterations' collection and update times
    wall_s: float  # the MLflow run's start to end (a resumed run includes its pauses)
    commit: str


def run_history(run_id: str) -> pd.DataFrame:
    """Every metric of a run, one row per logged step (column `iteration`), one column per metric."""
    from caiman.track.query import metric_history
    from caiman.track.store import client, retry_locked

    run = retry_locked(client().get_run)(run_id)
    columns = {}
    for key in sorted(run.data.metrics):
        hist = metric_history(run_id, key).drop_duplicates("step", keep="last")
        columns[key] = hist.set_index("step")["value"]
    frame = pd.DataFrame(columns).sort_index()
    frame.index.name = "iteration"
    return frame.reset_index()


def training_run(run_id: str, version: str, history: pd.DataFrame) -> TrainingRun:
    from caiman.track.store import client, retry_locked

    run = retry_locked(client().get_run)(run_id)
    compute = history.get("perf/collect_s", pd.Series(dtype=float)).fillna(0).sum()
    compute += history.get("perf/learn_s", pd.Series(dtype=float)).fillna(0).sum()
    end = run.info.end_time or run.info.start_time
    return TrainingRun(
        run_id=run_id,
        version=version,
        iterations=int(history["iteration"].max()) if len(history) else 0,
        compute_s=float(compute),
        wall_s=(end - run.info.start_time) / 1000.0,
        commit=run.data.tags.get("mlflow.source.git.commit", "unknown"),
    )


def curves_figure(history: pd.DataFrame, evaluation: LowLevelEval | None = None):
    """One panel per CURVE_KEYS entry against the training iteration; the evaluation's RMS and fall
    rate as dashed lines on the first two panels."""
    from caiman.report.figures import new_figure

    fig = new_figure(figsize=(12, 3.4), layout="constrained")
    axes = fig.subplots(1, len(CURVE_KEYS))
    for ax, (title, keys) in zip(axes, CURVE_KEYS.items(), strict=True):
        for key in keys:
            if key in history:
                rows = history[["iteration", key]].dropna()
                ax.plot(rows["iteration"], rows[key], label=key.split("/")[-1], linewidth=1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    if evaluation is not None:
        for i, axis in enumerate(AXES):
            axes[0].axhline(evaluation.rms[axis], color=f"C{i}", linestyle="--", linewidth=0.8)
        axes[1].axhline(evaluation.fall_rate, color="C0", linestyle="--", linewidth=0.8)
    axes[0].legend(fontsize=8)
    return fig


def write_lowlevel_report(
    robot: str,
    out: Path,
    alias: str = "latest",
    episodes: int = 256,
    seconds: float = 20.0,
    seed: int = 0,
    nthread: int = 1,
) -> Path:
    """The report of `lowlevel-<robot>@alias` in `out`; returns out/README.md."""
    from caiman.lowlevel.policy import registered_spec
    from caiman.lowlevel.train import resolve_lowlevel
    from caiman.report.figures import save
    from caiman.track.registry import model_version

    version, policy = resolve_lowlevel(robot, alias)
    spec = registered_spec(f"lowlevel-{robot}", version, policy)
    run_id = model_version(f"lowlevel-{robot}", version).run_id
    history = run_history(run_id)
    evaluation = evaluate_lowlevel(policy, spec, episodes, seconds, seed=seed, nthread=nthread)
    trained = training_run(run_id, version, history)

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(policy, out / "policy.pt")
    (out / "spec.json").write_text(json.dumps(spec.model_dump(mode="json"), indent=2, sort_keys=True) + "\n")
    history.to_csv(out / "history.csv", index=False, float_format="%.6g")
    result = {"training": asdict(trained), "evaluation": asdict(evaluation), "seed": seed, "targets": TARGETS}
    (out / "eval.json").write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    save(curves_figure(history, evaluation), out / "curves.png")
    readme = out / "README.md"
    readme.write_text(readme_text(robot, spec, trained, evaluation, seed, out))
    return readme


def _mark(value: float, target: float) -> str:
    return "meets" if math.isfinite(value) and value <= target else "misses"


def readme_text(
    robot: str, spec: LowLevelSpec, trained: TrainingRun, ev: LowLevelEval, seed: int, out: Path
) -> str:
    """The report's README: provenance, the evaluation against the targets, how to use the policy."""
    lines = [
        f"# lowlevel-{robot} version {trained.version}",
        "",
        f"Written by `caiman lowlevel report --robot {robot} --out {out}`. Trained by MLflow run "
        f"`{trained.run_id}` (spec hash `{spec.hash}`, profile `{spec.profile}`, seed {spec.seed}, git "
        f"commit `{trained.commit}`): {trained.iterations} PPO iterations of {spec.train.num_envs} envs x "
        f"{spec.train.steps_per_iteration} control steps, {trained.compute_s / 60:.1f} min of collection "
        f"and updates ({trained.wall_s / 60:.1f} min from the run's start to its end).",
        "",
        f"Evaluation: {ev.episodes} episodes of {ev.seconds:g} s on flat ground, commands drawn from the "
        f"spec's ranges (seed {seed}), no pushes, nominal physics, clean observations; the error over "
        "robots still up, 1 s after each command change.",
        "",
        "| quantity | measured | standing still | target | |",
        "|---|---|---|---|---|",
    ]
    for axis in AXES:
        target = TARGETS[axis]
        unit = "rad/s" if axis == "wz" else "m/s"
        lines.append(
            f"| tracking RMS {axis} ({unit}) | {ev.rms[axis]:.3f} | {ev.command_rms[axis]:.3f} | "
            f"<= {target:g} | {_mark(ev.rms[axis], target)} |"
        )
    lines.append(
        f"| fall rate | {ev.fall_rate:.3f} | | <= {TARGETS['fall_rate']:g} | "
        f"{_mark(ev.fall_rate, TARGETS['fall_rate'])} |"
    )
    lines += [
        "",
        "![learning curves](curves.png)",
        "",
        "Use it without the MLflow store (the spec.json beside it is read too):",
        "",
        "```bash",
        f"CAIMAN_LOWLEVEL_POLICY={out}/policy.pt caiman run --task single_object --method caiman "
        f"--set task.robot={robot}",
        "```",
        "",
        "Files: policy.pt (TorchScript, (N, 48) -> (N, 12)), spec.json, history.csv (every training "
        "metric per iteration), eval.json, curves.png/.pdf.",
        "",
    ]
    return "\n".join(lines)
