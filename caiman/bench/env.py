"""`caiman bench env`: HL steps per second of the env, of raw batched physics, and of a naive per-env loop.

- env: PushEnv.step with random commands (observations, resets, randomisation, everything);
- raw: the same model and initial states on a `mujoco.batch.Batch` with the same thread count, one
  `step(None, nstep)` per HL step and nothing else (but a copy back to the initial states once per
  episode length): the physical limit on this machine;
- naive: one MjData per env stepped from Python on one thread, gymnasium-style (`mj_step(m, d,
  nstep)` per env, an observation vector built per env, autoreset per env, then stacked, as
  gymnasium's SyncVectorEnv does);
- env_1thread: the env again on one thread, so that env / naive at the same thread count measures
  batching alone (env_over_naive_same_threads); env_over_naive compares the env on `nthread` threads
  with the one-thread loop, batching and threads together (the key kept from before).
Each is timed for `seconds` per repeat; they are interleaved `repeats` times and the median is
kept, so that load from other processes hits all alike.
"""

from __future__ import annotations

import json
import os
import statistics
import time

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch

from caiman.sim.env import PushEnv, wrap_angle
from caiman.spec import TaskSpec

KEYS = (
    "env_hl_steps_per_s",
    "raw_hl_steps_per_s",
    "naive_hl_steps_per_s",
    "env_over_raw",
    "env_over_naive",
    "env_1thread_hl_steps_per_s",
    "env_over_naive_same_threads",
    "nthread",
)


def random_commands(task: TaskSpec, n: int, k: int, seed: int) -> np.ndarray:
    """(k, n, 3) HL commands drawn uniformly within the task's command limits."""
    lim = np.array([task.command_limits.vx, task.command_limits.vy, task.command_limits.wz])
    return np.random.default_rng(seed).uniform(-lim, lim, (k, n, 3))


def calls_per_second(fn, seconds: float, min_calls: int = 3) -> float:
    """Calls of fn per second over at least `seconds` and min_calls calls."""
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and calls >= min_calls:
            return calls / dt


def interleaved_rates(runs: dict, seconds: float, repeats: int) -> dict[str, list[float]]:
    """Calls per second of each named function, measured `repeats` times in turn (so that load from
    other processes hits all alike)."""
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, fn in runs.items():
            rates[name].append(calls_per_second(fn, seconds))
    return rates


class _Naive:
    """A gymnasium-style vector env: a Python loop over one MjData per env."""

    def __init__(self, env: PushEnv):
        self.m = env.model
        self.nstep = round(env.task.hl_dt / env.task.physics_dt)
        self.datas = [env.batch.get_data(i) for i in range(env.num_envs)]
        self.init = [(d.qpos.copy(), d.mocap_pos.copy()) for d in self.datas]
        self.target = env.target.copy()
        self.walls = env._walls
        self.eps = env.task.success_threshold
        self.steps = np.zeros(env.num_envs, np.int64)
        self.max_steps = env.max_episode_length

    def step(self, actions: np.ndarray):
        obs, rew, done = [], [], []
        for i, d in enumerate(self.datas):
            d.ctrl[:3] = actions[i]
            mujoco.mj_step(self.m, d, self.nstep)
            q, v = d.qpos, d.qvel
            o = np.concatenate(
                [
                    [v[0], v[1], 0.0, 0.0, 0.0, v[2]],
                    q[0:2],
                    [wrap_angle(q[2])],
                    q[3:5],
                    [wrap_angle(q[5])],
                    self.target[i],
                    actions[i],
                    self.walls,
                ]
            ).astype(np.float32)
            r = float(np.linalg.norm(q[3:5] - self.target[i]) < self.eps)
            self.steps[i] += 1
            finished = self.steps[i] >= self.max_steps
            if finished:
                mujoco.mj_resetData(self.m, d)
                d.qpos[:], d.mocap_pos[:] = self.init[i]
                self.steps[i] = 0
            obs.append(o)
            rew.append(r)
            done.append(finished)
        return torch.from_numpy(np.stack(obs)), torch.tensor(rew), torch.tensor(done)


def bench_env(
    num_envs_list: list[int],
    task: TaskSpec | None = None,
    seconds: float = 0.5,
    repeats: int = 5,
    nthread: int | None = None,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """HL steps per second (env, raw, naive, env on one thread) and the ratios env/raw, env/naive
    (env on `nthread` threads, naive on one) and env/naive on one thread each, per env count.

    A rate counts env transitions: batch steps per second times the number of envs.

    Returns {str(num_envs): {key: value}} with the keys in KEYS.
    """
    if task is None:
        from caiman.catalog import Catalog

        task = Catalog().task("single_object")
    nthread = nthread or os.cpu_count() or 1
    results: dict[str, dict[str, float]] = {}
    for n in num_envs_list:
        rates = _bench_one(task, n, seconds, repeats, nthread, seed)
        # HL steps of single envs per second: batch calls per second times N
        e, r, v, e1 = (n * statistics.median(rates[x]) for x in ("env", "raw", "naive", "env_1thread"))
        results[str(n)] = dict(zip(KEYS, (e, r, v, e / r, e / v, e1, e1 / v, float(nthread)), strict=True))
    return results


def _bench_one(
    task: TaskSpec, n: int, seconds: float, repeats: int, nthread: int, seed: int
) -> dict[str, list]:
    """Batch calls per second of env, raw, naive and env_1thread, `repeats` interleaved measurements
    each."""
    env = PushEnv(task, n, seed, nthread=nthread)
    cmds = random_commands(task, n, 16, seed)
    tcmds = torch.from_numpy(cmds).float()
    raw = mjbatch.Batch(env.model, n, min(nthread, n))
    init = env.batch.state.copy()
    raw.state[:] = init
    raw_ctrl = raw.bind("ctrl")
    episode = env.max_episode_length
    naive = _Naive(env)
    nstep = round(task.hl_dt / task.physics_dt)
    k = {"env": 0, "raw": 0, "naive": 0, "env_1thread": 0}

    def run_env() -> None:
        env.step(tcmds[k["env"] % 16])
        k["env"] += 1

    def run_raw() -> None:
        if k["raw"] % episode == 0:  # back to the start states, so robots meet objects as often as in the env
            raw.state[:] = init
        raw_ctrl[:, :3] = cmds[k["raw"] % 16]
        raw.step(None, nstep)
        k["raw"] += 1

    def run_naive() -> None:
        naive.step(cmds[k["naive"] % 16])
        k["naive"] += 1

    runs = {"env": run_env, "raw": run_raw, "naive": run_naive}
    if nthread > 1:
        env1 = PushEnv(task, n, seed, nthread=1)

        def run_env1() -> None:
            env1.step(tcmds[k["env_1thread"] % 16])
            k["env_1thread"] += 1

        runs["env_1thread"] = run_env1
    for fn in runs.values():  # warm-up
        fn()
    rates = interleaved_rates(runs, seconds, repeats)
    if nthread == 1:  # the env itself runs on one thread
        rates["env_1thread"] = rates["env"]
    return rates


def format_bench(results: dict[str, dict[str, float]]) -> str:
    """A plain-text table of bench_env's results."""
    nthread = next(iter(results.values()), {}).get("nthread", 1)
    lines = [
        f"{'envs':>6} {'env HL/s':>10} {'raw HL/s':>10} {'naive HL/s':>11} {'env1 HL/s':>10} {'env/raw':>8} "
        f"{'env/naive':>10} {'env1/naive':>11}"
    ]
    for n, r in results.items():
        lines.append(
            f"{n:>6} {r['env_hl_steps_per_s']:>10.1f} {r['raw_hl_steps_per_s']:>10.1f} "
            f"{r['naive_hl_steps_per_s']:>11.1f} {r['env_1thread_hl_steps_per_s']:>10.1f} {r['env_over_raw']:>8.3f} "
            f"{r['env_over_naive']:>10.2f} {r['env_over_naive_same_threads']:>11.2f}"
        )
    lines.append(
        f"env, raw: {nthread:.0f} threads; naive and env1: 1 thread. env/naive mixes batching and threads; "
        "env1/naive is batching alone (same thread count)."
    )
    return "\n".join(lines)


def print_bench(results: dict[str, dict[str, float]], as_json: bool = False) -> None:
    """Print bench_env's results as a table, or as one JSON object."""
    print(json.dumps(results) if as_json else format_bench(results))
