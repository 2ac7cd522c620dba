"""Training benchmarks: where one iteration's time goes (`caiman bench train`), and the CAI share
(`caiman bench cai`), both from real training iterations of the paper profile's CAIMAN.

Phases of `bench train`, summing to the iteration (their shares sum to 1):
- physics: inside the low level's batched MuJoCo step (PushEnv.physics_s);
- policy: the actor's sampling, rsl-rl's storage (process_env_step) and the returns;
- cai: the CAI estimate on every step's reached state;
- obs_reward: the rest of the rollout (observations, resets, rewards, bookkeeping);
- dynamics: the dynamics model's gradient steps after the PPO update;
- ppo: the PPO update;
- eval: one evaluation at the paper's schedule (eval_episodes every eval_interval iterations),
  amortised per iteration.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from caiman.catalog import Catalog
from caiman.orchestrate.expand import resolve_single

PHASES = ("physics", "policy", "cai", "obs_reward", "dynamics", "ppo", "eval")


def _trainer(task: str, method: str, num_envs: int, folder: Path, nthread: int | None, sets: dict[str, Any]):
    from caiman.learn.trainer import Trainer

    spec = resolve_single(Catalog.from_env(), task, method, 0, "paper", {"train.num_envs": num_envs, **sets})
    return Trainer(spec, folder, sink=None, nthread=nthread)


def _warm_up(trainer, minimum: int) -> str | None:
    """At least `minimum` iterations, and until the dynamics model trains (its buffer past warm-up).

    Returns why the buffer cannot get there (then only `minimum` iterations run), else None.
    """
    dyn = trainer.dynamics
    need = dyn.spec.warmup_transitions if dyn is not None else 0
    if dyn is not None and need > dyn.buffer.capacity:
        why = f"train.dynamics.warmup_transitions ({need}) exceeds the replay buffer ({dyn.buffer.capacity})"
        need = 0
    else:
        why = None
    # unstable steps are not stored: allow twice the iterations the warm-up needs without them
    limit = minimum + 2 * -(-need // (trainer.env.num_envs * trainer.run.train.steps_per_iteration)) + 2
    done = 0
    while done < minimum or (need and len(dyn.buffer) < need):
        if done >= limit:
            return (
                f"the replay buffer holds {len(dyn.buffer)} of the {need} transitions it waits for "
                f"after {done} iterations (unstable steps are not stored)"
            )
        trainer._iteration()
        done += 1
    return why


def _no_training_reason(trainer, rows: list[dict[str, float]], why: str | None) -> str | None:
    """Why the timed iterations did no dynamics gradient steps (unlike real training), or None."""
    dyn = trainer.dynamics
    if dyn is None:
        return "the method learns no dynamics model"
    if not dyn.model.trainable:
        return f"the {dyn.model.kind} dynamics model has no parameters to train"
    if dyn.spec.updates_per_iteration == 0:
        return "train.dynamics.updates_per_iteration is 0"
    if why is not None or not all("dynamics/loss" in m for m in rows):
        return why or "the dynamics model did not train in every timed iteration"
    return None


def phase_seconds(m: dict[str, float]) -> dict[str, float]:
    """One iteration's metrics (perf/*) as seconds per phase (eval excluded)."""
    physics, policy, cai = m["perf/physics_s"], m["perf/policy_s"], m["perf/cai_s"]
    return {
        "physics": physics,
        "policy": policy,
        "cai": cai,
        "obs_reward": max(0.0, m["perf/collect_s"] - physics - policy - cai),
        "dynamics": m.get("perf/dynamics_s", 0.0),
        "ppo": m["perf/learn_s"],
    }


def bench_train(
    num_envs_list: list[int],
    iterations: int = 3,
    warmup: int = 2,
    task: str = "single_wall",
    method: str = "caiman",
    nthread: int | None = None,
    sets: dict[str, Any] | None = None,
) -> dict[str, dict[str, float]]:
    """Per env count: seconds per iteration (training plus amortised evaluation) and each phase's
    share, medians over `iterations` timed iterations after `warmup` (and the dynamics warm-up)."""
    out: dict[str, dict[str, float]] = {}
    for n in num_envs_list:
        with tempfile.TemporaryDirectory() as tmp:
            trainer = _trainer(task, method, n, Path(tmp), nthread, sets or {})
            _warm_up(trainer, warmup)
            rows = [phase_seconds(trainer._iteration()) for _ in range(iterations)]
            t = trainer.run.train
            t0 = time.perf_counter()
            trainer._evaluate()
            eval_s = time.perf_counter() - t0
        seconds = {p: statistics.median(r[p] for r in rows) for p in PHASES if p != "eval"}
        seconds["eval"] = eval_s / t.eval_interval
        total = sum(seconds.values())
        result = {"s_per_iteration": total, "eval_run_s": eval_s, "iterations": iterations}
        result.update({f"{p}_share": seconds[p] / total for p in PHASES})
        result.update({f"{p}_s": seconds[p] for p in PHASES})
        out[str(n)] = result
    return out


def format_bench_train(results: dict[str, dict[str, float]]) -> str:
    """A plain-text table of bench_train's results."""
    head = f"{'envs':>6} {'s/iter':>8} " + " ".join(f"{p:>10}" for p in PHASES)
    lines = [head]
    for n, r in results.items():
        shares = " ".join(f"{r[f'{p}_share']:>10.3f}" for p in PHASES)
        lines.append(f"{n:>6} {r['s_per_iteration']:>8.3f} {shares}")
    return "\n".join(lines)


def bench_cai(
    num_envs: int = 256,
    iterations: int = 6,
    task: str = "single_object",
    nthread: int | None = None,
    sets: dict[str, Any] | None = None,
) -> dict:
    """Train CAIMAN for a few iterations at `num_envs` and time its parts inside the same iterations.

    The warm-up runs until the dynamics model trains (its replay buffer past warmup_transitions), so
    every timed iteration includes dynamics training at any env count, as in real training. Where it
    cannot (the profile's dynamics settings), `dynamics_trained` is False, `note` says why, and the
    note is printed to stderr, since the share then leaves out the dynamics model's training.
    """
    with tempfile.TemporaryDirectory() as tmp:
        trainer = _trainer(task, "caiman", num_envs, Path(tmp), nthread, sets or {})
        why = _warm_up(trainer, 1)
        rows = [trainer._iteration() for _ in range(iterations)]
        note = _no_training_reason(trainer, rows, why)
    shares, totals = [], []
    for m in rows:
        total = m["perf/collect_s"] + m["perf/learn_s"] + m["perf/dynamics_s"]
        shares.append((m["perf/cai_s"] + m["perf/dynamics_s"]) / total)
        totals.append(total)
    result = {
        "num_envs": num_envs,
        "iterations": iterations,
        "cai_share": statistics.median(shares),
        "cai_estimate_s": statistics.median(m["perf/cai_s"] for m in rows),
        "dynamics_train_s": statistics.median(m["perf/dynamics_s"] for m in rows),
        "iteration_s": statistics.median(totals),
        "dynamics_trained": note is None,
    }
    if note is not None:
        result["note"] = note
        print(f"bench cai: no dynamics training in the timed iterations: {note}", file=sys.stderr)
    return result
