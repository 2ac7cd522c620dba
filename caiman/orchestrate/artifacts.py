"""The files a training run hands to its tracker: evaluation GIFs (an `on_eval` hook) and, at the
end, the exported HL policy and the trained dynamics model.

Orchestration owns this wiring so that the tracker (caiman.track.run) only uploads files and the
trainer (caiman.learn.trainer) never knows where its results go.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from caiman.spec import RunSpec

if TYPE_CHECKING:
    from caiman.learn.trainer import EvalHook, Trainer
    from caiman.sim.lowlevel.go2_policy import Go2Policy
    from caiman.track.run import RunTracker

GIFS_ENV = "CAIMAN_EVAL_GIFS"  # "0" turns evaluation GIFs off whatever --gifs says


def gifs_enabled(gifs: bool) -> bool:
    """Whether evaluation GIFs are rendered: asked for, and not switched off by CAIMAN_EVAL_GIFS=0."""
    return gifs and os.environ.get(GIFS_ENV, "1") != "0"


def eval_gif_hook(spec: RunSpec, tracker: RunTracker, lowlevel_policy: Go2Policy | None) -> EvalHook:
    """An on_eval hook: one deterministic evaluation episode (the evaluation seed) as
    `eval/eval_<iteration>.gif` in the run, the Go2 walking under the run's own LL policy."""

    def on_eval(iteration: int, result: object, policy: Callable) -> None:
        from caiman.sim.evaluate import eval_seed
        from caiman.sim.render import render_rollout  # sets MUJOCO_GL; only when GIFs are on

        # rendering stays on the C backend (render.py reads PushEnv's MjData) whatever train.backend
        # is: the GIF only visualises the policy. A policy on cuda (untested) sees the C env's CPU
        # observations moved to its device, and hands back CPU commands.
        if spec.train.device != "cpu":
            policy = _on_host(policy, spec.train.device)
        with tempfile.TemporaryDirectory() as tmp:
            gif = Path(tmp) / f"eval_{iteration:05d}.gif"
            render_rollout(spec.task, policy, gif, seed=eval_seed(spec.seed), lowlevel_policy=lowlevel_policy)
            tracker.log_artifact(gif, "eval")

    return on_eval


def _on_host(policy: Callable, device: str) -> Callable:
    """`policy` on device-`device` tensors as a policy of CPU observations and commands."""
    from caiman.sim.backend import torch_device

    target = torch_device(device)

    def act(obs):
        return policy(obs.to(target)).cpu()

    return act


def finish_run(tracker: RunTracker, trainer: Trainer) -> None:
    """Export the final HL policy and (when one was trained) the dynamics model, and let the tracker
    upload them, register the residual and mark the run FINISHED."""
    with tempfile.TemporaryDirectory() as tmp:
        policy = trainer.export_policy(Path(tmp) / "policy.pt")
        dynamics = None
        if trainer.dynamics is not None and trainer.dynamics.model.trainable:
            dynamics = Path(tmp) / "dynamics"
            dynamics.mkdir()
            trainer.dynamics.save_model(dynamics / "model.pt")
        tracker.finish(policy, dynamics)
