"""`caiman bench env --backend warp`: HL steps per second of the MuJoCo Warp env beside the C env.

- env: WarpPushEnv.step with random commands (observations, resets, randomisation, everything);
- raw: the same env's physics alone, one replay of the captured HL-step graph (the substeps and the
  sensor copies) per HL step: the physical limit of the backend on this device;
- c_env: caiman.sim.env.PushEnv on the CPU's threads with the same commands, for the ratio
  warp_over_c (how much faster, or slower, warp is than the C backend here).

As in caiman.bench.env, each is timed for `seconds` per repeat, interleaved `repeats` times, and the
median is kept. Building a WarpPushEnv compiles its kernels once per machine (cached in .cache/warp);
that time is outside the measurement and reported as build_s.
"""

from __future__ import annotations

import os
import statistics
import time

import torch

from caiman.bench.env import interleaved_rates, random_commands
from caiman.sim.backend import check_available, torch_device
from caiman.sim.env import PushEnv
from caiman.spec import TaskSpec

WARP_KEYS = (
    "env_hl_steps_per_s",
    "raw_hl_steps_per_s",
    "env_over_raw",
    "c_env_hl_steps_per_s",
    "warp_over_c",
    "build_s",
    "nthread",
)


def bench_env_warp(
    num_envs_list: list[int],
    task: TaskSpec,
    device: str = "cpu",
    seconds: float = 0.5,
    repeats: int = 3,
    nthread: int | None = None,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """HL steps per second of WarpPushEnv (env and physics alone) on `device` and of the C PushEnv on
    `nthread` CPU threads, per env count. Returns {str(num_envs): {key: value}} with WARP_KEYS."""
    check_available("warp", device, ("--backend", "--device"))  # a missing extra or GPU: one line
    from caiman.sim.warp.env import WarpPushEnv

    nthread = nthread or os.cpu_count() or 1
    results: dict[str, dict[str, float]] = {}
    for n in num_envs_list:
        t0 = time.perf_counter()
        wenv = WarpPushEnv(task, n, seed=seed, device=torch_device(device), graph=True)
        cenv = PushEnv(task, n, seed, nthread=nthread)
        rates, build_s = _rates(wenv, cenv, task, seconds, repeats, seed, t0)
        e, r, c = (n * statistics.median(rates[x]) for x in ("env", "raw", "c_env"))
        results[str(n)] = dict(zip(WARP_KEYS, (e, r, e / r, c, e / c, build_s, float(nthread)), strict=True))
    return results


def _rates(wenv, cenv: PushEnv, task: TaskSpec, seconds: float, repeats: int, seed: int, t0: float):
    """Batch calls per second of the warp env, its physics alone and the C env, `repeats` interleaved
    measurements each; and the seconds from t0 to the end of the warm-up (build, capture, compile)."""
    n = cenv.num_envs
    cmds = torch.from_numpy(random_commands(task, n, 16, seed)).float()
    wcmds = cmds.to(wenv.device)
    k = {"env": 0, "c_env": 0}

    def run_env() -> None:
        wenv.step(wcmds[k["env"] % 16])
        k["env"] += 1

    def run_raw() -> None:  # the low level's HL step alone, under the last commands (planar: the graph)
        with wenv._ordered():
            wenv.lowlevel.advance(wenv.prev_action)
        if wenv._cuda:
            torch.cuda.synchronize(wenv.device)

    def run_c() -> None:
        cenv.step(cmds[k["c_env"] % 16])
        k["c_env"] += 1

    runs = {"env": run_env, "raw": run_raw, "c_env": run_c}
    for fn in runs.values():  # warm-up: the first env step captures the graph (and compiles)
        fn()
    build_s = time.perf_counter() - t0
    return interleaved_rates(runs, seconds, repeats), build_s


def format_bench_warp(results: dict[str, dict[str, float]], device: str) -> str:
    """A plain-text table of bench_env_warp's results."""
    nthread = next(iter(results.values()), {}).get("nthread", 1)
    lines = [
        f"{'envs':>6} {'warp env HL/s':>14} {'warp raw HL/s':>14} {'env/raw':>8} {'C env HL/s':>11} "
        f"{'warp/C':>7} {'build s':>8}"
    ]
    for n, r in results.items():
        lines.append(
            f"{n:>6} {r['env_hl_steps_per_s']:>14.1f} {r['raw_hl_steps_per_s']:>14.1f} {r['env_over_raw']:>8.3f} "
            f"{r['c_env_hl_steps_per_s']:>11.1f} {r['warp_over_c']:>7.3f} {r['build_s']:>8.1f}"
        )
    lines.append(
        f"warp on {device} (one captured graph per HL step); C env on {nthread:.0f} CPU threads. "
        "build s: env construction, graph capture and, on a new machine, kernel compilation."
    )
    return "\n".join(lines)
