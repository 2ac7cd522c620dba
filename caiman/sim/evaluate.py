"""Evaluation: run a policy for E episodes and score success at the episode's end."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from tensordict import TensorDict

from caiman.sim.backend import make_env
from caiman.spec import TaskSpec

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

Policy = Callable[[TensorDict], torch.Tensor]
EVAL_SEED_OFFSET = 1_000_003  # evaluation envs never replay a training env's episodes


def eval_seed(seed: int) -> int:
    """The env seed of a run's evaluations (and its evaluation GIFs)."""
    return seed + EVAL_SEED_OFFSET


@dataclass(frozen=True)
class EvalResult:
    """Success rate and the per-episode object-target distance at the episode's end."""

    success_rate: float
    final_distances: np.ndarray  # (episodes,) m
    unstable_episodes: int = 0  # episodes cut short by a physics instability (counted as failures)


def evaluate(
    task: TaskSpec,
    policy: Policy,
    episodes: int,
    num_envs: int,
    seed: int,
    nthread: int | None = None,
    lowlevel_policy: Go2Policy | None = None,
    backend: str = "mujoco",
    device: str = "cpu",
) -> EvalResult:
    """Run `policy` for `episodes` full episodes on `num_envs` parallel envs (fewer if episodes is smaller).

    Deterministic for a given seed (and a deterministic policy). Domain randomisation stays on, as in
    training. Success is the object-target distance below task.success_threshold at the last step;
    an episode ended early by an instability counts as a failure, with its last finite distance.
    `lowlevel_policy`: the Go2's LL policy, loaded by the caller (see caiman.sim.lowlevel.factory).
    `backend`, `device`: the run's train.backend and train.device (caiman.sim.backend.make_env).
    """
    if episodes <= 0:
        raise ValueError("episodes must be > 0")
    n = min(num_envs, episodes)
    quota = math.ceil(episodes / n)
    env = make_env(task, n, seed, nthread, lowlevel_policy, backend=backend, device=device)
    dist = np.full((quota, n), np.nan)
    success = np.zeros((quota, n), bool)
    count = np.zeros(n, np.int64)
    unstable = np.zeros((quota, n), bool)
    obs = env.get_observations()
    with torch.inference_mode():
        while (count < quota).any():
            obs, _, dones, extras = env.step(policy(obs))
            ended = np.flatnonzero(dones.cpu().numpy().astype(bool) & (count < quota))
            if ended.size:
                k = count[ended]
                dist[k, ended] = extras["final_distance"].cpu().numpy()[ended]
                success[k, ended] = extras["success"].cpu().numpy()[ended]
                unstable[k, ended] = extras["unstable"].cpu().numpy()[ended]
                count[ended] += 1
    # episode order: every env's first episode, then every env's second, ...
    d, s, u = dist.reshape(-1)[:episodes], success.reshape(-1)[:episodes], unstable.reshape(-1)[:episodes]
    return EvalResult(success_rate=float(s.mean()), final_distances=d, unstable_episodes=int(u.sum()))
