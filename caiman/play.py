"""`caiman play RUN`: one episode of a tracked run's final policy on its own task, written as a GIF
with an overlay per frame (run, iteration, its eval success, time, contact, at target)."""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from caiman.errors import SpecError

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

SUCCESS_KEY = "eval/success_rate"
PROGRESS_KEY = "progress/iteration"


@dataclass
class PlayResult:
    """What `play` wrote: the GIF, its frame count, and what the overlay names."""

    out: Path
    frames: int
    run_id: str
    run_name: str
    iteration: int
    success: float | None  # the run's eval success at `iteration` (None: never evaluated)
    contact_steps: int
    reached: bool  # the object at the target at the episode's last step


def play(
    ref: str,
    out: Path,
    iteration: int | None = None,
    seed: int = 0,
    width: int = 640,
    height: int = 400,
    camera: str = "scene",
    frame_numbers: list[int] | None = None,
) -> PlayResult:
    """Roll out the final policy (TorchScript artifact policy/policy.pt) of the run `ref` names (spec
    hash, MLflow run id, models:/NAME/VERSION) on its task (its spec.json) and write `out`: a .gif of
    every HL step, or a .png strip of the frames `frame_numbers` (default: 5 evenly spaced).
    `iteration`: only the final one is stored; another is a SpecError naming it. `camera`: scene
    (the whole task) or follow (aimed between robot and object). PlayResult.frames counts the
    frames written."""
    import mlflow
    import torch

    from caiman.sim.render import CAMERAS, render_rollout
    from caiman.spec import RunSpec
    from caiman.track.lookup import find_tracked_run
    from caiman.track.query import metric_history
    from caiman.track.store import tracking_uri

    out = Path(out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise SpecError(
            "--out",
            f"expected a .gif (the episode) or .png (a strip of frames) file, got {out} (MP4 needs "
            "ffmpeg, which is not a dependency)",
        )
    if camera not in CAMERAS:
        raise SpecError("--camera", f"expected one of {', '.join(CAMERAS)}, got {camera!r}")
    if frame_numbers is not None and out.suffix.lower() != ".png":
        raise SpecError("--frames", "selects the frames of a .png strip; a .gif holds every frame")
    if frame_numbers is not None and (not frame_numbers or min(frame_numbers) < 0):
        raise SpecError("--frames", f"expected frame numbers >= 0, got {frame_numbers}")
    run = find_tracked_run(ref)
    run_id = run.info.run_id
    if run.info.status != "FINISHED":
        raise SpecError("RUN", f"run {run_id} is {run.info.status}: its policy is uploaded when it finishes")
    final = int(run.data.metrics.get(PROGRESS_KEY, 0))
    if iteration is not None and iteration != final:
        raise SpecError("--iteration", f"run {run_id} stores only its final policy (iteration {final})")
    uri = tracking_uri()
    with tempfile.TemporaryDirectory() as tmp:

        def fetch(path: str) -> Path:
            try:
                return Path(
                    mlflow.artifacts.download_artifacts(
                        run_id=run_id, artifact_path=path, dst_path=tmp, tracking_uri=uri
                    )
                )
            except Exception:
                raise SpecError("RUN", f"run {run_id} has no artifact {path} in {uri}") from None

        spec = RunSpec.model_validate(json.loads(fetch("spec.json").read_text()))
        if frame_numbers is not None and max(frame_numbers) >= spec.task.episode_steps:
            raise SpecError(
                "--frames",
                f"an episode has frames 0..{spec.task.episode_steps - 1}, got {max(frame_numbers)}",
            )
        policy = torch.jit.load(str(fetch("policy/policy.pt")))
        lowlevel = _lowlevel_policy(fetch) if spec.task.robot == "go2" else None
        contact: list[bool] = []
        at_target: list[bool] = []

        def on_step(obs, extras) -> None:
            contact.append(bool(extras["contact"][0]))
            at_target.append(bool(extras["success"][0]))

        frames = render_rollout(
            spec.task,
            lambda obs: policy(obs["policy"]),
            Path(tmp) / "episode.gif",
            seed=seed,
            width=width,
            height=height,
            on_step=on_step,
            lowlevel_policy=lowlevel,
            camera=camera,
        )
    evals = metric_history(run_id, SUCCESS_KEY)
    evals = evals[evals["step"] <= final]
    success = float(evals["value"].iloc[-1]) if len(evals) else None
    head = f"{spec.run_name} [{spec.hash}]  iteration {final}  eval success " + (
        "-" if success is None else f"{success:.2f}"
    )
    images = []
    for i, frame in enumerate(frames):
        touching = contact[i - 1] if i else False
        there = at_target[i - 1] if i else False
        line = f"t {i * spec.task.hl_dt:4.1f} s  contact {'yes' if touching else 'no '}  at target {'yes' if there else 'no'}"
        images.append(overlay(frame, [head, line]))
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".png":
        picked = frame_numbers if frame_numbers is not None else strip_frames(len(images))
        if max(picked) >= len(images):
            raise SpecError("--frames", f"the episode has frames 0..{len(images) - 1}, got {max(picked)}")
        images = [images[i] for i in picked]
        strip(images).save(out)
    else:
        duration = int(round(1000 * spec.task.hl_dt))  # real time: one frame per HL step
        images[0].save(out, save_all=True, append_images=images[1:], duration=duration, loop=0)
    return PlayResult(
        out, len(images), run_id, spec.run_name, final, success, sum(contact), bool(at_target[-1:] == [True])
    )


def strip_frames(count: int, n: int = 5) -> list[int]:
    """`n` frame numbers evenly spaced over 0..count-1, the first and the last included."""
    return sorted({round(k * (count - 1) / (n - 1)) for k in range(n)}) if count > 1 else [0]


def strip(images: list):
    """The images side by side, left to right, as one PIL image."""
    from PIL import Image

    out = Image.new("RGB", (sum(i.width for i in images), max(i.height for i in images)))
    x = 0
    for img in images:
        out.paste(img.convert("RGB"), (x, 0))
        x += img.width
    return out


def _lowlevel_policy(fetch) -> Go2Policy:
    """The Go2 LL policy the run pinned (its lowlevel/ artifacts), loaded."""
    from caiman.orchestrate.lowlevel_policy import load_pinned_policy

    found = sorted(fetch("lowlevel").rglob("*.pt"))
    if not found:
        raise SpecError("RUN", "a Go2 run without its pinned low-level policy (lowlevel/*.pt artifact)")
    return load_pinned_policy(found[0])


def overlay(frame: np.ndarray, lines: list[str]):
    """A PIL image of `frame` with `lines` in white on a dark band across its top."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(np.asarray(frame, dtype=np.uint8))
    draw = ImageDraw.Draw(img, "RGBA")
    font = ImageFont.load_default(size=max(10, img.height // 28))
    step = font.size + 4
    draw.rectangle([0, 0, img.width, 6 + step * len(lines)], fill=(0, 0, 0, 150))
    for k, text in enumerate(lines):
        draw.text((6, 4 + k * step), text, fill=(255, 255, 255, 255), font=font)
    return img
