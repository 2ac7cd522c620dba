"""Record the CAI-vs-contact trace (paper Fig. 6) from a trained CAIMAN run in the store.

One deterministic episode of the run's final HL policy on its own task: per HL step the CAI of the
reached state (from the run's final dynamics model, with the run's K, deviation and sigma) divided
by the run's alpha1 (a stated constant: 1 is where the paper's adaptive CAI weight starts to grow,
so an episode without contact stays near 0 instead of rising to its own maximum), the binary
robot-object contact, and the rendered frames; the title names the task, the run and its seed.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from caiman.report.build import TRACE_FILE

if TYPE_CHECKING:
    import torch

    from caiman.learn.dynamics import DynamicsModel
    from caiman.spec import RunSpec

TASK = "single_object"
FRAMES = 8  # frames in the strip above the plot


def find_caiman_run(experiment: str, task: str = TASK) -> str | None:
    """The run id of the newest FINISHED CAIMAN run on `task` in `experiment` (None if there is none)."""
    from caiman.track.query import experiment_runs

    runs = experiment_runs(experiment)
    if runs.empty:
        return None
    ok = runs[(runs.task == task) & (runs.variant == "caiman") & (runs.status == "FINISHED")]
    if ok.empty:
        return None
    return str(ok.sort_values(["seed", "start_time"]).iloc[0].run_id)


def run_artifacts(run_id: str, folder: str | Path) -> tuple[RunSpec, torch.jit.ScriptModule, DynamicsModel]:
    """A CAIMAN-family run's resolved spec, final HL policy and final dynamics model, downloaded into
    `folder` from the store."""
    import mlflow
    import torch

    from caiman.learn.dynamics import load_model
    from caiman.spec import RunSpec
    from caiman.track.store import tracking_uri

    uri = tracking_uri()

    def fetch(path: str) -> str:
        return mlflow.artifacts.download_artifacts(
            run_id=run_id, artifact_path=path, dst_path=str(folder), tracking_uri=uri
        )

    spec = RunSpec.model_validate(json.loads(Path(fetch("spec.json")).read_text()))
    return spec, torch.jit.load(fetch("policy/policy.pt")), load_model(fetch("dynamics/model.pt"))


def record_cai_trace(run_id: str, out: Path, seed: int = 0) -> Path:
    """Write out/cai_contact_trace.npz from the run's artifacts; returns its path."""
    from caiman.learn.influence import CAIEstimator
    from caiman.orchestrate.lowlevel_policy import lowlevel_policy_for
    from caiman.sim.render import render_rollout

    with tempfile.TemporaryDirectory() as tmp:
        spec, policy, model = run_artifacts(run_id, tmp)
        m = spec.method
        cai = CAIEstimator(model, K=m.K, deviation=m.action_deviation, sigma=m.sigma, seed=seed)
        values: list[float] = []
        contact: list[float] = []

        def on_step(obs, extras) -> None:
            values.append(float(cai(extras["next_state"])[0]))
            contact.append(float(extras["contact"][0]))

        frames = render_rollout(
            spec.task,
            lambda obs: policy(obs["policy"]),
            Path(tmp) / "episode.gif",
            seed=seed,
            lowlevel_policy=lowlevel_policy_for(spec.task),
            width=320,
            height=200,
            on_step=on_step,
        )
    raw = np.asarray(values)
    scale = float(spec.method.alpha1) if spec.method.alpha1 > 0 else 1.0
    out.mkdir(parents=True, exist_ok=True)
    path = out / TRACE_FILE
    picks = np.linspace(1, len(frames) - 1, min(FRAMES, len(frames) - 1)).round().astype(int)
    np.savez_compressed(
        path,
        cai=raw / scale,
        cai_raw=raw,
        cai_scale=scale,
        cai_scale_name="alpha1" if spec.method.alpha1 > 0 else "1",
        title=f"{spec.task.name}: run {spec.run_name} [{spec.hash}] ({spec.experiment}), seed {spec.seed}, "
        f"episode seed {seed}",
        contact=np.asarray(contact),
        frames=np.stack([frames[i] for i in picks]).astype(np.uint8),
        frame_steps=picks - 1,
        hl_dt=spec.task.hl_dt,
    )
    return path
