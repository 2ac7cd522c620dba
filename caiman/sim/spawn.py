"""Initial states of an episode: robot and object poses and the target, drawn from the task's ranges.

Robot and object are drawn uniformly in their boxes (x, y, yaw) and redrawn, for the envs whose
bounding circles overlap each other or a wall, up to SAMPLING_TRIES times. The draw order is part of
a run's identity: old checkpoints resume bit for bit only while it stays.
"""

from __future__ import annotations

import numpy as np

from caiman.sim import scene
from caiman.sim.robots import planar
from caiman.spec import TaskSpec

SAMPLING_TRIES = 200


def sample_initial(
    task: TaskSpec, rng: np.random.Generator, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot and object poses (n, 3) and targets (n, 2); rejects overlaps of robot, object, walls."""
    t = task
    robot, obj = np.zeros((n, 3)), np.zeros((n, 3))
    todo = np.arange(n)
    for _ in range(SAMPLING_TRIES):
        k = len(todo)
        robot[todo] = _uniform_pose(rng, t.robot_init, k)
        obj[todo] = _uniform_pose(rng, t.object_init, k)
        ok = _clear(robot[todo], obj[todo], t)
        todo = todo[~ok]
        if not todo.size:
            break
    else:
        raise ValueError(f"task {t.name}: could not sample non-overlapping initial poses")
    if t.target.kind == "fixed":
        target = np.broadcast_to(np.asarray(t.target.xy, float), (n, 2)).copy()
    else:
        target = np.stack([rng.uniform(*t.target.x, n), rng.uniform(*t.target.y, n)], axis=1)
    return robot, obj, target


def _uniform_pose(rng: np.random.Generator, r, n: int) -> np.ndarray:
    return np.stack([rng.uniform(*r.x, n), rng.uniform(*r.y, n), rng.uniform(*r.yaw, n)], axis=1)


def _clear(robot: np.ndarray, obj: np.ndarray, task: TaskSpec) -> np.ndarray:
    """Whether the bounding circles of robot and object overlap neither each other nor a wall."""
    rr, ro = planar.ROBOT.radius, scene.object_radius(task.object)
    ok = np.hypot(*(robot[:, :2] - obj[:, :2]).T) > rr + ro
    for w in task.walls:
        for p, r in ((robot, rr), (obj, ro)):
            ok &= _wall_distance(p[:, :2], w) > r
    return ok


def _wall_distance(p: np.ndarray, w) -> np.ndarray:
    """Distance from points (n, 2) to a wall's footprint rectangle."""
    c, s = np.cos(w.yaw), np.sin(w.yaw)
    d = p - np.array([w.x, w.y])
    lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    ex = np.maximum(np.abs(lx) - w.length / 2, 0)
    ey = np.maximum(np.abs(ly) - w.thickness / 2, 0)
    return np.hypot(ex, ey)
