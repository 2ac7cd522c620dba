"""A run's memory estimate and the limit it is checked against."""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path
from typing import Any

from caiman.errors import SpecError
from caiman.spec.base import MEMORY_ENV, MEMORY_SHARE
from caiman.spec.method import MethodSpec
from caiman.spec.task import TaskSpec

# --------------------------------------------------------------------------- memory

# Simulation memory per env: MuJoCo state rows, bound fields and the env's own arrays. Measured
# ~4 KiB per planar env (16384 envs, after a few steps); go2 (22 qpos, 18 qvel, the low-level MLP
# run per env) assumed 4x that. Both doubled to stay on the high side.
SIM_BYTES_PER_ENV = {"planar": 8 << 10, "go2": 32 << 10}
_F32 = 4


def _mlp_params(n_in: int, dims: list[int], n_out: int) -> int:
    sizes = [n_in, *dims, n_out]
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def memory_estimate(
    train: Any,
    task: TaskSpec | None = None,
    method: MethodSpec | None = None,
    *,
    robot: str | None = None,
    obs: int | None = None,
    actions: int = 3,
) -> list[tuple[str, int, str]]:
    """The bytes a run allocates that grow with its spec, by part: (part, bytes, what drives it).

    On the high side (float32 tensors, every observation group stored in the rollout, a few
    temporaries per tensor); fixed costs (the libraries, one MjData per thread) are left out.
    Without a task and a method it counts the parts every run has (planar, no walls, no CAI, no
    replay buffer), so a training budget refused alone would be refused in any run. `train` is a
    TrainSpec or anything with its num_envs, steps_per_iteration, ppo and policy (the low level's, with
    its robot, policy observation width `obs` and `actions`)."""
    robot = robot or (task.robot if task is not None else "planar")
    walls = len(task.walls) if task is not None else 0
    n, t = train.num_envs, train.steps_per_iteration
    n_eval = min(getattr(train, "eval_num_envs", 0), train.eval_episodes)
    policy_in, full_in = obs or 17 + 3 * walls, 64 + 3 * walls
    # per env step: policy, critic, state, object and full observations; action, mean, std; 6 scalars
    per_step = 2 * policy_in + 12 + 2 + full_in + 3 * actions + 6
    parts = [
        (
            "simulation",
            (n + n_eval) * SIM_BYTES_PER_ENV.get(robot, SIM_BYTES_PER_ENV["go2"]),
            f"num_envs={n}" + (f" + eval_num_envs={n_eval}" if n_eval else ""),
        ),
        ("rollout", n * t * per_step * _F32, f"num_envs x steps_per_iteration={t}"),
    ]
    minibatch = -(-n * t // train.ppo.num_mini_batches)
    pol = train.policy
    params = _mlp_params(policy_in, pol.actor_hidden_dims, actions) + _mlp_params(
        policy_in, pol.critic_hidden_dims, 1
    )
    acts = minibatch * (sum(pol.actor_hidden_dims) + sum(pol.critic_hidden_dims) + 2 * policy_in)
    cai = method is not None and method.bonus == "cai"
    learned = cai and method.dynamics in ("learned", "residual")
    if method is not None and method.bonus == "rnd":
        r = method.rnd
        params += _mlp_params(full_in, r.predictor_hidden_dims, r.num_outputs)
        params += _mlp_params(full_in, r.target_hidden_dims, r.num_outputs)
        acts += minibatch * (sum(r.predictor_hidden_dims) + sum(r.target_hidden_dims))
    if learned:
        d = train.dynamics
        params += _mlp_params(32, d.hidden_dims, 2)
        acts += d.batch_size * (sum(d.hidden_dims) + 32)
    # parameters: weights, gradients and Adam's two moments; activations: output, pre-activation, gradient
    parts.append(("networks", 4 * _F32 * params + 3 * _F32 * acts, "hidden dims, PPO mini-batch size"))
    if cai:
        k = method.K
        nbytes = n * k * k * 4 * _F32  # the K x K distances of every env and three temporaries of that size
        if learned:
            nbytes += n * k * (2 * max(train.dynamics.hidden_dims, default=0) + 32) * _F32
        parts.append(("CAI", nbytes, f"num_envs x method.K^2 = {n} x {k}^2"))
    if learned:
        size = train.dynamics.buffer_size
        parts.append(("replay buffer", size * 17 * _F32, f"train.dynamics.buffer_size={size}"))
    return parts


def format_bytes(n: float) -> str:
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    i = 0
    while n >= 1024 and i < len(units) - 1:
        n, i = n / 1024, i + 1
    return f"{n:.0f} {units[i]}" if i == 0 else f"{n:.1f} {units[i]}"


@functools.cache
def physical_memory() -> int | None:
    """Bytes of physical memory, or the cgroup's limit when lower; None where unknown."""
    try:
        total: int | None = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = None
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = int(text) if total is None else min(total, int(text))
    return total


def memory_limit() -> tuple[float, str]:
    """The most bytes a run's estimate may take, and where that limit comes from."""
    raw = os.environ.get(MEMORY_ENV, "").strip()
    if raw:
        try:
            gib = float(raw)
        except ValueError:
            gib = math.nan
        if not gib > 0:
            raise SpecError(MEMORY_ENV, f"expected a positive number of GiB (inf: no limit), got {raw!r}")
        return gib * 2**30, f"{MEMORY_ENV}={raw}"
    total = physical_memory()
    if total is None:
        return math.inf, "physical memory unknown"
    return (
        MEMORY_SHARE * total,
        f"{MEMORY_SHARE:.0%} of {format_bytes(total)} physical memory; {MEMORY_ENV} overrides",
    )


def memory_problem(parts: list[tuple[str, int, str]]) -> str | None:
    """Why a run with these parts (memory_estimate) does not fit, or None when it does."""
    total = sum(nbytes for _, nbytes, _ in parts)
    limit, where = memory_limit()
    if total <= limit:
        return None
    ranked = sorted(parts, key=lambda p: -p[1])
    big = [p for i, p in enumerate(ranked) if i == 0 or p[1] >= total / 10]  # the parts that matter
    shown = ", ".join(f"{name} {format_bytes(nbytes)} ({why})" for name, nbytes, why in big)
    return f"estimated memory {format_bytes(total)} is above the limit of {format_bytes(limit)} ({where}): {shown}"
