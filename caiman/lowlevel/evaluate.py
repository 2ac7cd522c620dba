"""Evaluation of a low-level policy: velocity-tracking error per command axis and the fall rate.

Episodes of `seconds` on flat ground, no pushes, nominal physics (no domain randomisation) and clean
observations; commands are drawn from the spec's ranges and redrawn on its schedule. The tracking
error is command - measured (vx, vy in the base frame, yaw rate), over the steps of robots still
up, excluding the first `settle_s` after each new command (the response time); its RMS per axis is
reported beside `command_rms`, the error a robot standing still would have on the same steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from caiman.sim.go2_velocity import Go2VelocityEnv
from caiman.sim.go2_velocity_terms import OBS_LAYOUT
from caiman.spec.lowlevel import LowLevelSpec

AXES = ("vx", "vy", "wz")
Policy = Callable[[torch.Tensor], torch.Tensor]  # (N, 48) policy observations -> (N, 12) actions


@dataclass(frozen=True)
class LowLevelEval:
    """Tracking RMS per axis (m/s, m/s, rad/s), the same for standing still (command_rms), and the
    share of episodes that ended early (falls, physics instabilities included; `unstable` counts those)."""

    rms: dict[str, float]
    command_rms: dict[str, float]
    fall_rate: float
    episodes: int
    seconds: float
    unstable: int = 0

    def metrics(self, prefix: str = "eval/") -> dict[str, float]:
        out = {f"{prefix}rms_{a}": v for a, v in self.rms.items()}
        out.update({f"{prefix}command_rms_{a}": v for a, v in self.command_rms.items()})
        out[f"{prefix}fall_rate"] = self.fall_rate
        return out


def load_policy(path: str | Path) -> torch.jit.ScriptModule:
    """An exported TorchScript low-level policy (observation normalisation included)."""
    return torch.jit.load(str(path), map_location="cpu")


def evaluate_lowlevel(
    policy: Policy | str | Path,
    spec: LowLevelSpec,
    episodes: int,
    seconds: float = 20.0,
    *,
    num_envs: int | None = None,
    seed: int | None = None,
    settle_s: float = 1.0,
    nthread: int | None = None,
) -> LowLevelEval:
    """Run `policy` (a callable on policy observations, or a TorchScript file) for `episodes` episodes
    of `seconds` each, `num_envs` (default min(episodes, 256)) at a time. Deterministic per seed."""
    if episodes <= 0:
        raise ValueError("episodes must be > 0")
    steps = round(seconds / spec.timing.control_dt)
    if steps < 1 or abs(steps * spec.timing.control_dt - seconds) > 1e-9:
        raise ValueError(
            f"seconds={seconds} must be a positive multiple of control_dt={spec.timing.control_dt}"
        )
    if isinstance(policy, str | Path):
        policy = load_policy(policy)
    data = spec.model_dump()
    data["timing"]["episode_s"] = seconds
    espec = type(spec).model_validate(data)
    n = min(num_envs or 256, episodes)
    seed = spec.seed + 1_000_003 if seed is None else seed
    env = Go2VelocityEnv(espec, n, seed, nthread, randomize=False, pushes=False, noise=False)
    settle = round(settle_s / spec.timing.control_dt)

    sq_err = np.zeros(3)
    sq_cmd = np.zeros(3)
    count = 0
    falls = 0
    unstable = 0
    done_episodes = 0
    for _ in range(math.ceil(episodes / n)):
        take = min(n, episodes - done_episodes)
        counted = np.arange(n) < take
        obs = env.reset()
        alive = np.ones(n, bool)
        since = np.full(n, -1, np.int64)  # control steps since the command changed
        last_cmd = obs["critic"][:, OBS_LAYOUT["command"]].numpy().astype(np.float64)
        with torch.inference_mode():
            for _ in range(steps):
                obs, _, dones, extras = env.step(policy(obs["policy"]))
                cmd = extras["command"].numpy().astype(np.float64)
                since = np.where((cmd != last_cmd).any(axis=1), 0, since + 1)
                fell = extras["fell"].numpy() | extras["unstable"].numpy()
                use = alive & ~fell & (since >= settle) & counted
                err = extras["tracking_error"].numpy().astype(np.float64)
                sq_err += np.square(err[use]).sum(axis=0)
                sq_cmd += np.square(cmd[use]).sum(axis=0)
                count += int(use.sum())
                falls += int((alive & fell & counted).sum())
                unstable += int((alive & extras["unstable"].numpy() & counted).sum())
                alive &= ~dones.numpy().astype(bool)
                last_cmd = cmd
        done_episodes += take
    denom = max(count, 1)
    rms = {a: float(math.sqrt(v / denom)) for a, v in zip(AXES, sq_err, strict=True)}
    crms = {a: float(math.sqrt(v / denom)) for a, v in zip(AXES, sq_cmd, strict=True)}
    if count == 0:
        rms = {a: float("nan") for a in AXES}
        crms = {a: float("nan") for a in AXES}
    return LowLevelEval(rms, crms, falls / episodes, episodes, seconds, unstable)
