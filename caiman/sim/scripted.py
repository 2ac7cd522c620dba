"""A hand-written pushing controller on the HL observation: for smoke tests, demos and sanity checks.

It walks around the object to the point behind it (on the line from the target through the
object), faces the target and pushes, steering to keep the object on that line. Walls across the
x axis (the wall tasks' layout) are passed by detour subgoals: push the object sideways to clear
the wall's nearer end, then past the wall, then on to the next wall or the target.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from caiman.sim import scene
from caiman.sim.env import wrap_angle
from caiman.spec import TaskSpec


class ScriptedPusher:
    """Callable policy: observations -> (vx, vy, wz) commands in the robot frame."""

    def __init__(self, task: TaskSpec, speed: float = 0.8, gain: float = 2.0):
        self.task = task
        self.speed = speed
        self.gain = gain
        self.contact_gap = scene.pushing_half_length(task) + 0.5 * task.object.size[0]
        self.object_clearance = scene.object_radius(task.object) + 0.1  # object centre to wall end
        self.clearance = scene.ROBOT.radius + self.object_clearance  # robot centre to object centre
        lim = task.command_limits
        self.limits = np.array([lim.vx, lim.vy, lim.wz])
        self.walls = sorted(task.walls, key=lambda w: w.x)
        for w in self.walls:
            if abs(abs(np.sin(w.yaw)) - 1.0) > 1e-3:
                raise ValueError(
                    f"the scripted pusher detours only walls across the x axis (yaw +-pi/2), not yaw {w.yaw}"
                )

    def subgoal(self, po: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Where to push each object next: a detour point of the first wall not yet passed, else the target.

        Each subgoal lies beyond the threshold that switches to the next one (0.15 m sideways, to
        x = wall + 0.9 m past it), so the object crosses the threshold before it reaches the subgoal.
        """
        goal = target.copy()
        todo = np.ones(len(po), bool)
        for w in self.walls:
            half = 0.5 * w.length
            passed = po[:, 0] > w.x + 0.5 * w.thickness + self.object_clearance
            low, high = w.y - half - self.object_clearance, w.y + half + self.object_clearance
            blocked = (po[:, 1] > low) & (po[:, 1] < high)
            # pass the end nearer the target's side, ties going to the end nearer the object
            cost_low = np.abs(low - target[:, 1]) + 0.5 * np.abs(po[:, 1] - low)
            cost_high = np.abs(high - target[:, 1]) + 0.5 * np.abs(po[:, 1] - high)
            gap = np.where(cost_low < cost_high, low - 0.15, high + 0.15)
            front = w.x - 0.5 * w.thickness - self.object_clearance - 0.05  # clear of the wall
            aside = np.stack([np.minimum(po[:, 0], front), gap], axis=1)
            beyond = np.stack([np.full(len(po), w.x + 0.9), po[:, 1]], axis=1)
            here = todo & ~passed
            goal[here] = np.where(blocked[here, None], aside[here], beyond[here])
            todo &= passed
        return goal

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        o = obs["policy"].cpu().numpy().astype(np.float64)
        pr, yaw, po, pt = o[:, 6:8], o[:, 8], o[:, 9:11], o[:, 12:14]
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
