"""`caiman probe task`: how solvable and how discoverable a task is, without any learning.

Three scripted policies run on the real env (domain randomisation on, as in training):
- scripted: the hand-written pusher with its wall detours (caiman.sim.scripted): is the task
  solvable in its episode length? Success is judged as in evaluation, at the episode's end.
- straight: the same pusher blind to the walls: do the walls block the direct push?
- random-direction: the wall-blind pusher aimed at a pseudo-target in a random direction, redrawn
  every 2 to 6 s. It stands in for a policy that pushes (as a CAI bonus rewards) but has not found
  the sparse reward yet. Its discovery rate is the share of HL steps at which the object is within
  eps_s of the target: how often the task reward is seen by undirected pushing.

- arena: the box the scripted pusher's object path (and the target) spans, widened by a spare
  margin: an object-out-of-bounds arena chosen from the task's solution, not from any learning run.

- release: the object alone (robot and walls out of the way), launched along its own x axis (a
  cart's rolling axis) at the robot's top forward speed (command_limits.vx) and left to coast; its
  release distance is how far it travels, the longest over the corners of the mass and friction
  randomisation. The robot can push but not pull or brake, so an object that coasts farther than
  the success threshold after a push at the target cannot be left there by pushing alone.

Each estimate runs batches of episodes until its relative standard error is at most `rel_error`
(or `max_episodes` are spent; the error reached is reported either way). A rate's error is taken
over episodes (the mean of per-episode step shares), since the steps of one episode are correlated.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from tensordict import TensorDict

from caiman.sim.env import PushEnv
from caiman.sim.layout import POLICY
from caiman.sim.scene import target_points
from caiman.sim.scripted import ScriptedPusher
from caiman.spec import TaskSpec

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

PSEUDO_TARGET_M = 3.0  # how far ahead of the object the random pusher aims (m)
REDRAW_S = (2.0, 6.0)  # a new random direction after this long (s)


class RandomDirectionPusher:
    """The wall-blind scripted pusher driving each object toward its own random direction."""

    def __init__(self, task: TaskSpec, num_envs: int, seed: int):
        self.pusher = ScriptedPusher(task.model_copy(update={"walls": []}))
        self.rng = np.random.default_rng(seed)
        lo, hi = (round(s / task.hl_dt) for s in REDRAW_S)
        self.redraw = (lo, hi)
        self.angle = self.rng.uniform(-np.pi, np.pi, num_envs)
        self.left = self.rng.integers(lo, hi + 1, num_envs)

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        due = self.left <= 0
        if due.any():
            self.angle[due] = self.rng.uniform(-np.pi, np.pi, int(due.sum()))
            self.left[due] = self.rng.integers(self.redraw[0], self.redraw[1] + 1, int(due.sum()))
        self.left -= 1
        policy = obs["policy"].clone()
        po = policy[:, POLICY.object_xy].numpy().astype(np.float64)
        aim = po + PSEUDO_TARGET_M * np.stack([np.cos(self.angle), np.sin(self.angle)], axis=1)
        policy[:, POLICY.target] = torch.from_numpy(aim.astype(np.float32))
        return self.pusher(TensorDict({"policy": policy}, batch_size=obs.batch_size))


@dataclass(frozen=True)
class Estimate:
    """A mean over episodes, its relative standard error and the episodes it took."""

    value: float
    rel_error: float
    episodes: int


@dataclass(frozen=True)
class TaskProbe:
    task: str
    episode_s: float
    scripted_success: float
    straight_success: float | None  # None: the task has no walls
    discovery_rate: float
    release_distance: float  # m, the longest coast over the randomisation's corners
    release_speed: float  # m/s, the launch speed (command_limits.vx)
    success_threshold: float  # m, the task's eps_s, which release_distance is read against
    scripted: Estimate
    straight: Estimate | None
    discovery: Estimate

    def as_dict(self) -> dict:
        """Plain data; an error that could not be estimated (no variance yet) is None."""

        def finite(x):
            if isinstance(x, dict):
                return {k: finite(v) for k, v in x.items()}
            return None if isinstance(x, float) and not math.isfinite(x) else x

        return finite(asdict(self))


def _rel_error(values: np.ndarray) -> float:
    mean = float(values.mean())
    if len(values) < 2:
        return math.inf
    se = float(values.std(ddof=1)) / math.sqrt(len(values))
    return se / mean if mean > 0 else math.inf


def episode_outcomes(
    task: TaskSpec,
    policy_for,
    episodes: int,
    num_envs: int,
    seed: int,
    nthread: int | None = None,
    lowlevel_policy: Go2Policy | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(success at the episode's end, share of steps at the target) for `episodes` full episodes of
    `policy_for(num_envs)` on a fresh env; envs start desynchronised only by their own resets."""
    n = min(num_envs, episodes)
    env = PushEnv(task, n, seed, nthread=nthread, lowlevel_policy=lowlevel_policy)
    policy = policy_for(n)
    success, share = [], []
    at_target = np.zeros(n)
    steps = np.zeros(n)
    obs = env.get_observations()
    with torch.inference_mode():
        while len(success) < episodes:
            obs, _, dones, extras = env.step(policy(obs))
            at_target += extras["success"].numpy()
            steps += 1
            for i in np.flatnonzero(dones.numpy()):
                if len(success) < episodes:
                    success.append(float(extras["success"][i]) * (not bool(extras["unstable"][i])))
                    share.append(at_target[i] / steps[i])
                at_target[i] = steps[i] = 0
    return np.array(success), np.array(share)


def _estimate(
    task: TaskSpec,
    policy_for,
    pick: int,
    rel_error: float,
    batch: int,
    max_episodes: int,
    seed: int,
    nthread: int | None,
    lowlevel_policy: Go2Policy | None,
    stop_at_certainty: bool = False,
) -> Estimate:
    """Batches of `batch` episodes (seeds seed, seed+1, ...) until the relative error is reached."""
    values: list[np.ndarray] = []
    k = 0
    while True:
        outcome = episode_outcomes(task, policy_for, batch, batch, seed + k, nthread, lowlevel_policy)[pick]
        values.append(outcome)
        k += 1
        allv = np.concatenate(values)
        err = _rel_error(allv)
        certain = stop_at_certainty and allv.min() == allv.max()  # all 0 or all 1: no variance to shrink
        if err <= rel_error or len(allv) >= max_episodes or (certain and len(allv) >= 2 * batch):
            return Estimate(float(allv.mean()), err, len(allv))


RELEASE_MAX_S = 15.0  # coasting is cut off after this long (an object still moving counts as inf)


def release_distance(
    task: TaskSpec, nthread: int | None = None, lowlevel_policy: Go2Policy | None = None
) -> float:
    """How far the object coasts after a launch at command_limits.vx along its own x axis, alone in
    the scene; the longest over the nominal parameters and the corners of the mass x friction
    randomisation (m). inf if it is still moving after RELEASE_MAX_S."""
    r = task.randomization
    masses = sorted({task.object.mass, *(r.object_mass or ())})
    frictions = sorted({task.object.friction, *(r.object_friction or ())})
    combos = np.array([(m, mu) for m in masses for mu in frictions])
    n = len(combos)
    env = PushEnv(
        task.model_copy(update={"walls": []}), n, 0, nthread=nthread, lowlevel_policy=lowlevel_policy
    )
    ids = np.arange(n)
    env._apply_object_params(ids, combos[:, 0], combos[:, 1])
    start = np.array([0.0, 0.0, 0.0])
    env.place(ids, robot=np.array([-4.0, 4.0, 0.0]), obj=start)
    env._qvel[:, env._ov] = [task.command_limits.vx, 0.0, 0.0]
    stop = torch.zeros(n, 3)
    for _ in range(round(RELEASE_MAX_S / task.hl_dt)):
        env.step(stop)
        if np.abs(env._qvel[:, env._ov]).max() < 1e-4:
            p = env.object_pose()
            return float(np.hypot(p[:, 0] - start[0], p[:, 1] - start[1]).max())
    return math.inf


def probe_task(
    task: TaskSpec,
    rel_error: float = 0.1,
    batch: int = 256,
    max_episodes: int = 65536,
    seed: int = 0,
    nthread: int | None = None,
    lowlevel_policy: Go2Policy | None = None,
) -> TaskProbe:
    """The scripted pusher's success, the wall-blind pusher's success (walls only) and the
    random-direction pusher's discovery rate on `task`, each to `rel_error` where affordable (a Go2
    task walks under `lowlevel_policy`)."""
    args = (rel_error, batch, max_episodes, seed, nthread, lowlevel_policy)
    scripted = _estimate(task, lambda n: ScriptedPusher(task), 0, *args, stop_at_certainty=True)
    straight = None
    if task.walls:
        blind = task.model_copy(update={"walls": []})
        straight = _estimate(task, lambda n: ScriptedPusher(blind), 0, *args, stop_at_certainty=True)
    discovery = _estimate(task, lambda n: RandomDirectionPusher(task, n, seed + 17), 1, *args)
    return TaskProbe(
        task.name,
        task.episode_s,
        scripted.value,
        None if straight is None else straight.value,
        discovery.value,
        release_distance(task, nthread, lowlevel_policy),
        task.command_limits.vx,
        task.success_threshold,
        scripted,
        straight,
        discovery,
    )


ARENA_STEP = 0.5  # m: arena bounds are rounded outward to this grid (E4's arena is on it)


@dataclass(frozen=True)
class ArenaProbe:
    """The scripted pusher's object path extent (with the target's) and the arena around it (m)."""

    task: str
    episodes: int
    path_x: tuple[float, float]
    path_y: tuple[float, float]
    spare: float
    arena_x: tuple[float, float]
    arena_y: tuple[float, float]

    def as_set(self) -> str:
        """The arena as a --set / YAML override."""
        return f"task.arena={{x: [{self.arena_x[0]:g}, {self.arena_x[1]:g}], y: [{self.arena_y[0]:g}, {self.arena_y[1]:g}]}}"


def probe_arena(
    task: TaskSpec, spare: float = 1.3, episodes: int = 128, seed: int = 0, nthread: int | None = None
) -> ArenaProbe:
    """Run the scripted pusher for `episodes` full episodes (domain randomisation on) and take the
    box every object centre and target stays in; the arena is that box widened by `spare` on each
    side, made symmetric about y = 0 (every task is laid out about the x axis, and a policy may take
    the mirror route round a wall the pusher passes on one side) and rounded outward to ARENA_STEP."""
    n = min(episodes, 256)
    env = PushEnv(task.model_copy(update={"arena": None}), n, seed, nthread=nthread)
    policy = ScriptedPusher(task)
    points = [np.array(target_points(task), dtype=float), env.object_pose()[:, :2].copy()]
    done_count = 0
    obs = env.get_observations()
    with torch.inference_mode():
        while done_count < episodes:
            obs, _, dones, _ = env.step(policy(obs))
            points.append(env.object_pose()[:, :2].copy())  # a reset env shows its new spawn
            done_count += int(dones.sum())
    allp = np.concatenate(points)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    half_y = max(abs(lo[1]), abs(hi[1]))
    out_lo = np.floor((np.array([lo[0], -half_y]) - spare) / ARENA_STEP + 1e-9) * ARENA_STEP
    out_hi = np.ceil((np.array([hi[0], half_y]) + spare) / ARENA_STEP - 1e-9) * ARENA_STEP
    return ArenaProbe(
        task.name,
        done_count,
        (round(float(lo[0]), 3), round(float(hi[0]), 3)),
        (round(float(lo[1]), 3), round(float(hi[1]), 3)),
        spare,
        (float(out_lo[0]), float(out_hi[0])),
        (float(out_lo[1]), float(out_hi[1])),
    )


def format_arena(probe: ArenaProbe) -> str:
    """Plain-text lines of an ArenaProbe."""
    return (
        f"{probe.task}: the scripted pusher's object path and the target over {probe.episodes} episodes "
        f"span x [{probe.path_x[0]:g}, {probe.path_x[1]:g}], y [{probe.path_y[0]:g}, {probe.path_y[1]:g}] m\n"
        f"  arena with {probe.spare:g} m to spare: {probe.as_set()}"
    )


def format_probe(probe: TaskProbe) -> str:
    """Plain-text lines of a TaskProbe."""

    def line(label: str, est: Estimate, what: str) -> str:
        err = "inf" if math.isinf(est.rel_error) else f"{est.rel_error:.1%}"
        return f"  {label:<18}{est.value:.4g} {what} (rel. error {err}, {est.episodes} episodes)"

    lines = [f"{probe.task} ({probe.episode_s:g} s episodes):"]
    lines.append(line("scripted pusher", probe.scripted, "success at the episode's end"))
    if probe.straight is not None:
        lines.append(line("wall-blind pusher", probe.straight, "success (walls block it when ~0)"))
    lines.append(line("random direction", probe.discovery, "of steps at the target (discovery rate)"))
    verdict = "within" if probe.release_distance <= probe.success_threshold else "beyond"
    lines.append(
        f"  {'release':<18}{probe.release_distance:.3f} m coasting after a {probe.release_speed:g} m/s push "
        f"({verdict} the {probe.success_threshold:g} m success threshold)"
    )
    return "\n".join(lines)
