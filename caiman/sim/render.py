"""Offscreen pictures of a task's scene and GIFs of rollouts (MUJOCO_GL=egl by default)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from PIL import Image  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from caiman.sim import scene  # noqa: E402
from caiman.sim.env import PushEnv  # noqa: E402
from caiman.spec import TaskSpec  # noqa: E402

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy


def scene_camera(task: TaskSpec, azimuth: float = 60.0, elevation: float = -42.0) -> mujoco.MjvCamera:
    """A free camera that frames the robot's and object's start, the walls and the target, from above at an angle."""
    lo, hi = scene.scene_bounds(task)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [*(0.5 * (lo + hi)), 0.0]
    cam.distance = 0.8 * float(np.hypot(*(hi - lo))) + 1.5
    cam.azimuth, cam.elevation = azimuth, elevation
    return cam


CAMERAS = ("scene", "follow")


def follow_camera(distance: float = 4.5, azimuth: float = 60.0, elevation: float = -38.0) -> mujoco.MjvCamera:
    """A free camera aimed, frame by frame (see aim_between), at the point between robot and object."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def aim_between(cam: mujoco.MjvCamera, env: PushEnv, sim: int = 0) -> None:
    """Point `cam` at the midpoint of env `sim`'s robot and object, backing off as they part so that
    both stay in view."""
    robot, obj = env.lowlevel.pose()[sim, :2], env.object_pose()[sim, :2]
    mid = 0.5 * (robot + obj)
    cam.lookat[:] = [float(mid[0]), float(mid[1]), 0.0]
    cam.distance = max(4.5, 1.6 * float(np.linalg.norm(robot - obj)) + 2.5)


def _frame(renderer: mujoco.Renderer, env: PushEnv, cam: mujoco.MjvCamera, sim: int = 0) -> np.ndarray:
    model = env.batch.get_model(sim)
    data = env.batch.get_data(sim)
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=cam)
    return renderer.render().copy()


def _use_requested_backend() -> None:
    """If mujoco was imported before MUJOCO_GL was set, switch its GL context class to the requested one."""
    from mujoco.rendering.classic import gl_context

    want = os.environ.get("MUJOCO_GL", "").lower()
    if want == getattr(gl_context, "_MUJOCO_GL", want):
        return
    if want == "egl":
        from mujoco.egl import GLContext
    elif want == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        return
    gl_context.GLContext = GLContext


def _renderer(env: PushEnv, width: int, height: int) -> mujoco.Renderer:
    _use_requested_backend()
    try:
        return mujoco.Renderer(env.model, height=height, width=width)
    except Exception as err:  # noqa: BLE001 - the GL backends raise assorted types
        raise RuntimeError(
            f"offscreen rendering failed ({err}); set MUJOCO_GL=egl (or osmesa) before mujoco is imported"
        ) from err


def render_task(
    task: TaskSpec,
    out: Path,
    width: int = 1280,
    height: int = 800,
    lowlevel_policy: Go2Policy | None = None,
) -> np.ndarray:
    """Write a PNG of the task's scene (robot and object at the centre of their start ranges); returns
    the image. A Go2 task needs its `lowlevel_policy` (see caiman.sim.lowlevel.factory)."""
    env = PushEnv(task, 1, seed=0, nthread=1, lowlevel_policy=lowlevel_policy)
    robot = np.array([np.mean(task.robot_init.x), np.mean(task.robot_init.y), 0.0])
    obj = np.array([np.mean(task.object_init.x), np.mean(task.object_init.y), 0.0])
    env.place([0], robot=robot, obj=obj, target=np.asarray(scene.initial_target(task)))
    with _renderer(env, width, height) as renderer:
        img = _frame(renderer, env, scene_camera(task))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(out)
    return img


def render_rollout(
    task: TaskSpec,
    policy: Callable[[TensorDict], torch.Tensor],
    out: Path,
    seed: int = 0,
    fps: float = 5.0,
    width: int = 640,
    height: int = 400,
    steps: int | None = None,
    on_step: Callable[[TensorDict, dict], None] | None = None,
    lowlevel_policy: Go2Policy | None = None,
    camera: str = "scene",
) -> list[np.ndarray]:
    """Run one episode of `policy` and write it as a GIF, one frame per HL step (fps 5 is real time).

    `on_step(obs_before, extras)` sees every step (e.g. to record CAI and contact beside the frames).
    `lowlevel_policy`: the Go2's LL policy, loaded by the caller (see caiman.sim.lowlevel.factory).
    `camera`: scene (fixed, framing the whole task) or follow (aimed between robot and object).
    Returns the frames (height, width, 3) uint8.
    """
    out = Path(out)
    if out.suffix.lower() != ".gif":
        raise ValueError(f"{out}: only .gif is supported (Pillow)")
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, not {camera!r}")
    env = PushEnv(task, 1, seed=seed, nthread=1, lowlevel_policy=lowlevel_policy)
    follow = camera == "follow"
    cam = follow_camera() if follow else scene_camera(task)
    steps = steps or task.episode_steps
    frames = []
    obs = env.get_observations()
    with _renderer(env, width, height) as renderer, torch.inference_mode():
        if follow:
            aim_between(cam, env)
        frames.append(_frame(renderer, env, cam))
        for _ in range(steps):
            before = obs
            obs, _, dones, extras = env.step(policy(obs))
            if on_step is not None:
                on_step(before, extras)
            if bool(dones[0]):
                break  # the env has already reset: the last frame would show the next episode
            if follow:
                aim_between(cam, env)
            frames.append(_frame(renderer, env, cam))
    out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return frames
