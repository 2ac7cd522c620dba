"""`caiman bench robot`: HL steps per second of the same task with the Go2 and with the planar base.

Both are PushEnv.step under the same random commands (observations, resets, randomisation,
everything); the Go2 runs its LL policy 10 times per HL step (caiman.sim.lowlevel.go2). The two are
timed `seconds` per repeat, interleaved `repeats` times, and the median of each is kept, so that
load from other processes hits both alike.
"""

from __future__ import annotations

import os
import statistics
from typing import TYPE_CHECKING

import torch

from caiman.bench.env import calls_per_second, random_commands
from caiman.sim.env import PushEnv
from caiman.spec import TaskSpec

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

ROBOTS = ("planar", "go2")


def bench_robot(
    num_envs_list: list[int],
    task: TaskSpec,
    seconds: float = 1.0,
    repeats: int = 5,
    nthread: int | None = None,
    seed: int = 0,
    lowlevel_policy: Go2Policy | None = None,
) -> dict[str, dict[str, float]]:
    """{str(num_envs): {"planar_hl_steps_per_s", "go2_hl_steps_per_s", "go2_over_planar"}}; a rate
    counts env transitions (batch steps per second times the number of envs). The Go2 walks under
    `lowlevel_policy` (resolved by the caller; see make_lowlevel)."""
    nthread = nthread or os.cpu_count() or 1
    torch.set_num_threads(nthread)
    results: dict[str, dict[str, float]] = {}
    for n in num_envs_list:
        rates = _bench_one(task, n, seconds, repeats, nthread, seed, lowlevel_policy)
        planar, go2 = (statistics.median(rates[r]) for r in ROBOTS)
        results[str(n)] = {
            "planar_hl_steps_per_s": planar,
            "go2_hl_steps_per_s": go2,
            "go2_over_planar": go2 / planar,
        }
    return results


def _stepper(env: PushEnv, cmds: torch.Tensor):
    calls = [0]

    def step() -> None:
        env.step(cmds[calls[0] % len(cmds)])
        calls[0] += 1

    return step


def _bench_one(
    task: TaskSpec, n: int, seconds: float, repeats: int, nthread: int, seed: int, policy: Go2Policy | None
) -> dict:
    """HL steps per second of each robot, `repeats` interleaved measurements each."""
    cmds = torch.from_numpy(random_commands(task, n, 16, seed)).float()
    steps = {
        r: _stepper(
            PushEnv(
                task.model_copy(update={"robot": r}),
                n,
                seed,
                nthread=nthread,
                lowlevel_policy=policy if r == "go2" else None,
            ),
            cmds,
        )
        for r in ROBOTS
    }
    for step in steps.values():  # warm-up
        step()
    rates: dict[str, list[float]] = {r: [] for r in ROBOTS}
    for _ in range(repeats):
        for r in ROBOTS:
            rates[r].append(n * calls_per_second(steps[r], seconds))
    return rates


def format_bench_robot(results: dict[str, dict[str, float]], source: str = "") -> str:
    """A plain-text table of bench_robot's results."""
    lines = [f"{'envs':>6} {'planar HL/s':>12} {'go2 HL/s':>10} {'go2/planar':>11}"]
    for n, r in results.items():
        lines.append(
            f"{n:>6} {r['planar_hl_steps_per_s']:>12.1f} {r['go2_hl_steps_per_s']:>10.1f} "
            f"{r['go2_over_planar']:>11.3f}"
        )
    if source:
        lines.append(f"go2 low level: {source}")
    return "\n".join(lines)
