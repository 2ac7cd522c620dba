"""`caiman lowlevel report`: a registered LL policy as a committable folder.

It writes the policy itself (policy.pt and the spec.json it was trained with, so that
CAIMAN_LOWLEVEL_POLICY can point at the folder's policy.pt on a machine without the store), the
training run's metric history (history.csv), its learning curves (curves.png/.pdf), a fresh
evaluation (eval.json, caiman.lowlevel.evaluate) and a README.md with the figures beside the
issue's targets.

The default folder is `reports/lowlevel-<robot>` for the default profile, whose report is committed
(its policy ships with the repository), and `reports/lowlevel-<robot>-<profile>` for any other
(`default_report_folder`). A folder that already holds a report is only replaced by a report of the
same robot and profile whose policy is the same file or evaluates no worse (`replace_refusal`);
anything else is a SpecError before a file is written, unless `force`.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import pandas as pd

from caiman.errors import SpecError
from caiman.lowlevel.evaluate import AXES, LowLevelEval, evaluate_lowlevel
from caiman.spec.lowlevel import LowLevelSpec, lowlevel_model_name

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


def default_report_folder(robot: str, profile: str = "default") -> Path:
    """Where `caiman lowlevel report` writes without --out (relative to the working folder):
    `reports/lowlevel-<robot>` (the committed report) for the default profile, else
    `reports/lowlevel-<robot>-<profile>` (e.g. reports/lowlevel-go2-smoke)."""
    return Path("reports") / lowlevel_model_name(robot, profile)


# Files whose presence makes a folder hold a report (the ones a replacement would overwrite first).
REPORT_MARKERS = ("README.md", "policy.pt")


def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _score(evaluation: dict) -> tuple[int, float]:
    """(targets met, -sum of value / target): higher is better; a missing or NaN value misses."""
    values = {**evaluation.get("rms", {}), "fall_rate": evaluation.get("fall_rate")}
    met, excess = 0, 0.0
    for key, target in TARGETS.items():
        value = values.get(key)
        value = float(value) if isinstance(value, int | float) and math.isfinite(value) else math.inf
        met += value <= target
        excess += value / target
    return met, -excess


def _summary(evaluation: dict) -> str:
    rms = evaluation.get("rms", {})
    parts = [f"{a} {rms[a]:.3f}" for a in AXES if isinstance(rms.get(a), int | float)]
    fall = evaluation.get("fall_rate")
    if isinstance(fall, int | float):
        parts.append(f"fall rate {fall:.3f}")
    return f"meets {_score(evaluation)[0]} of {len(TARGETS)} targets: " + ", ".join(parts)


def replace_refusal(
    out: Path, robot: str, profile: str, policy: Path, evaluation: LowLevelEval | None = None
) -> str | None:
    """Why the report of `policy` (`robot`, `profile`) must not replace what `out` holds, or None.

    A folder without README.md and policy.pt holds no report: None. Otherwise the old report must be
    of the same robot and profile (its spec.json), and its policy.pt the same file, or, once
    `evaluation` is given, evaluate no worse than its eval.json: no fewer targets met, and at the same
    count, no larger sum of value / target over the four (evaluations of different lengths or seeds
    are compared as they are; --force decides otherwise)."""
    out = Path(out)
    present = [name for name in REPORT_MARKERS if (out / name).exists()]
    if not present:
        return None
    old_spec = _read_json(out / "spec.json")
    if old_spec is None:
        return f"holds {' and '.join(present)} without a readable spec.json, not a low-level report"
    old = (str(old_spec.get("robot")), str(old_spec.get("profile", "default")))
    if old != (robot, profile):
        return (
            f"holds the report of a {old[0]} {old[1]}-profile policy, not of this {robot} "
            f"{profile}-profile one"
        )
    old_policy = out / "policy.pt"
    if old_policy.is_file() and old_policy.read_bytes() == Path(policy).read_bytes():
        return None  # the same policy, evaluated afresh
    if evaluation is None:
        return None  # decided once the new policy is evaluated
    old_eval = (_read_json(out / "eval.json") or {}).get("evaluation")
    if not isinstance(old_eval, dict):
        return "holds the report of another policy without an eval.json to compare this one with"
    new_eval = asdict(evaluation)
    if _score(new_eval) < _score(old_eval):
        return (
            f"holds the report of a better policy ({_summary(old_eval)}) than this one ({_summary(new_eval)})"
        )
    return None


def _refuse(out: Path, reason: str, robot: str, profile: str) -> SpecError:
    return SpecError(
        "--out",
        f"{out} {reason}; refusing to overwrite it: pass --out with another folder (this profile's "
        f"default is {default_report_folder(robot, profile)}) or --force to replace it",
    )


def write_lowlevel_report(
    robot: str,
    out: Path | None = None,
    alias: str = "latest",
    episodes: int = 256,
    seconds: float = 20.0,
    seed: int = 0,
    nthread: int = 1,
    profile: str = "default",
    force: bool = False,
) -> Path:
    """The report of `lowlevel_model_name(robot, profile)@alias` in `out` (None:
    `default_report_folder(robot, profile)`); returns out/README.md.

    Without `force`, a folder that holds another report is replaced only as `replace_refusal` allows;
    otherwise it is a SpecError (one line naming --out and --force) raised before anything is
    written: the profile check before the evaluation, the comparison with the old evaluation after
    it, and both before the first file."""
    from caiman.orchestrate.lowlevel_policy import registered_spec
    from caiman.report.figures import save
    from caiman.track.models import model_version, resolve_lowlevel

    out = Path(out) if out is not None else default_report_folder(robot, profile)
    name = lowlevel_model_name(robot, profile)
    version, policy = resolve_lowlevel(robot, alias, profile)
    if not force and (reason := replace_refusal(out, robot, profile, policy)):
        raise _refuse(out, reason, robot, profile)
    spec = registered_spec(name, version, policy)
    run_id = model_version(name, version).run_id
    history = run_history(run_id)
    evaluation = evaluate_lowlevel(policy, spec, episodes, seconds, seed=seed, nthread=nthread)
    trained = training_run(run_id, version, history)
    if not force and (reason := replace_refusal(out, robot, profile, policy, evaluation)):
        raise _refuse(out, reason, robot, profile)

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
    profile = "" if spec.profile == "default" else f" --profile {spec.profile}"
    lines = [
        f"# {lowlevel_model_name(robot, spec.profile)} version {trained.version}",
        "",
        f"Written by `caiman lowlevel report --robot {robot}{profile} --out {out}`. Trained by MLflow run "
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
