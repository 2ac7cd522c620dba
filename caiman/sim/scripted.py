"""A hand-written pushing controller on the HL observation: for smoke tests, demos, sanity checks and
`caiman probe task`.

It walks around the object to the point behind it (on the line from its subgoal through the
object), faces the subgoal and pushes, steering to keep the object on that line. With walls across
the x axis (the wall tasks' layout) the object follows one path: from the spawn area's centre past
each wall's chosen end (`margin` beyond the object's clearance) to the target; the subgoal is a
point `lookahead` metres further along that path than the object (a carrot), so the push direction
turns smoothly, but never past the waypoint in front of a wall, which would cut the wall's corner.

Measured (128 episodes of 20 s, seed 0, isotropic friction): lookahead 2.0 m and margin 0.4 m solve
single_wall in 1.0 and the two-wall multi_wall in 0.99 of episodes; pushing to one detour subgoal
at a time (stop, walk round the object, push sideways) solved multi_wall in 0.0, a carrot of 0.5 m
in 0.0, of 1.2 m in 0.50 (it jams the box on the first wall's end).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from caiman.sim import scene
from caiman.sim.env import wrap_angle
from caiman.sim.layout import POLICY
from caiman.sim.robots import planar
from caiman.spec import TaskSpec


class ScriptedPusher:
    """Callable policy: observations -> (vx, vy, wz) commands in the robot frame."""

    def __init__(
        self,
        task: TaskSpec,
        speed: float = 0.8,
        gain: float = 2.0,
        lookahead: float = 2.0,
        margin: float = 0.4,
    ):
        self.task = task
        self.speed = speed
        self.gain = gain
        self.lookahead = lookahead
        self.contact_gap = scene.pushing_half_length(task) + 0.5 * task.object.size[0]
        self.object_clearance = scene.object_radius(task.object) + 0.1  # object centre to wall end
        self.clearance = planar.ROBOT.radius + self.object_clearance  # robot centre to object centre
        lim = task.command_limits
        self.limits = np.array([lim.vx, lim.vy, lim.wz])
        self.walls = sorted(task.walls, key=lambda w: w.x)
        for w in self.walls:
            if abs(abs(np.sin(w.yaw)) - 1.0) > 1e-3:
                raise ValueError(
                    f"the scripted pusher detours only walls across the x axis (yaw +-pi/2), not yaw {w.yaw}"
                )
        self.path, self.hard = self._path(margin)

    def _path(self, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """The object's path (waypoints) and the indices of the waypoints in front of a wall.

        Each wall is passed at the end that costs less sideways travel, from the previous pass to the
        target's side; an area target is aimed at through its centre.
        """
        init = self.task.object_init
        y = float(np.mean(init.y))
        target = self.task.target
        goal = (
            tuple(target.xy)
            if target.kind == "fixed"
            else (float(np.mean(target.x)), float(np.mean(target.y)))
        )
        points, hard = [(float(np.mean(init.x)), y)], []
        for w in self.walls:
            reach = 0.5 * w.length + self.object_clearance + margin
            ends = (w.y - reach, w.y + reach)
            gy = min(ends, key=lambda e: abs(e - goal[1]) + abs(e - y))
            dx = 0.5 * w.thickness + self.object_clearance + 0.1
            hard.append(len(points))
            points += [(w.x - dx, gy), (w.x + dx, gy)]
            y = gy
        points.append(goal)
        return np.array(points), np.array(hard, int)

    def subgoal(self, po: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Where to push each object next: `lookahead` further along the path than the object's
        projection on it, capped at the next waypoint in front of a wall until the object is within
        0.3 m of it; the last stretch aims at the env's own target."""
        path = self.path
        a, seg = path[:-1], np.diff(path, axis=0)
        length = np.linalg.norm(seg, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(length)])
        t = np.clip(((po[:, None, :] - a[None]) * seg[None]).sum(-1) / length**2, 0.0, 1.0)
        proj = a[None] + t[..., None] * seg[None]
        k = np.linalg.norm(po[:, None, :] - proj, axis=-1).argmin(1)
        s = cum[k] + t[np.arange(len(po)), k] * length[k]
        ahead = cum[self.hard][None, :]
        caps = np.where(ahead > s[:, None] + 0.3, ahead, np.inf).min(1, initial=np.inf)
        s = np.minimum(s + self.lookahead, np.minimum(caps, cum[-1]))
        j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(length) - 1)
        u = np.clip((s - cum[j]) / length[j], 0.0, 1.0)
        goal = a[j] + u[:, None] * seg[j]
        last = j == len(length) - 1
        # on the last stretch: the env's own target (an area target differs per env)
        goal[last] = np.where((u[last] >= 1.0)[:, None], target[last], goal[last])
        past = po[:, 0] > self.walls[-1].x + 0.5 * self.walls[-1].thickness + self.object_clearance
        goal[past] = target[past]
        return goal

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        o = obs["policy"].cpu().numpy().astype(np.float64)
        pr, yaw, po, pt = (
            o[:, POLICY.robot_xy],
            o[:, POLICY.robot_yaw],
            o[:, POLICY.object_xy],
            o[:, POLICY.target],
        )
        if self.walls:
            pt = self.subgoal(po, pt)
        to_t = pt - po
        d = to_t / np.maximum(np.linalg.norm(to_t, axis=1, keepdims=True), 1e-6)
        normal = np.stack([-d[:, 1], d[:, 0]], axis=1)
        rel = pr - po
        along, across = (rel * d).sum(1), (rel * normal).sum(1)

        behind = po - d * (self.contact_gap + 0.05)
        # in front of or beside the object: go around it on the robot's side first
        side = np.where(across >= 0, 1.0, -1.0)[:, None]
        around = po + normal * side * self.clearance - d * (self.contact_gap + 0.05)
        waypoint = np.where((along > -self.contact_gap + 0.1)[:, None], around, behind)
        v = self.gain * (waypoint - pr)

        aligned = (along < -self.contact_gap + 0.15) & (np.abs(across) < 0.12)
        # slow down near the target: a rolling object coasts on
        speed = np.minimum(self.speed, 0.8 * np.linalg.norm(to_t, axis=1))[:, None]
        push = d * speed - normal * (2.0 * across)[:, None]
        v = np.where(aligned[:, None], push, v)
        # stop pushing once the object is there
        v = np.where((np.linalg.norm(to_t, axis=1) < 0.1)[:, None], 0.0, v)

        heading = np.arctan2(d[:, 1], d[:, 0])
        wz = 2.0 * wrap_angle(heading - yaw)
        c, s = np.cos(yaw), np.sin(yaw)
        cmd = np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], wz], axis=1)
        return torch.from_numpy(np.clip(cmd, -self.limits, self.limits).astype(np.float32))
