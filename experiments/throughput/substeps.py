"""Substeps probe: does physics_dt 0.02 (10 substeps per HL step) keep the pushing dynamics of dt 0.01?

What it measures, per task (all five by default) and per physics_dt in (0.01, 0.02):

1. Open loop, same commands. N envs (--envs, 64) built with the same seed under each dt, so the same
   initial states and DR draws (the initial observations are compared, and a difference is reported
   and fails the task). The scripted pusher (caiman.sim.scripted.ScriptedPusher) drives the dt 0.01
   envs for one episode (task.episode_steps HL steps); its command tensors are recorded and replayed
   unchanged under dt 0.02. Reported: the final object displacement d = |p_o(T) - p_o(0)| per env
   under each dt and |d_0.02 - d_0.01| (median, 90th percentile, max; in m, and relative to d_0.01 on
   the envs whose box moved > 0.05 m under dt 0.01), the object position gap |p_o^0.02(t) - p_o^0.01(t)|
   (median and max at the end, max over the episode), the share of env-steps whose robot-object
   contact flag (extras["contact"]) agrees (also on the pushing steps alone, where the dt 0.01 box
   moved > 1 cm in the HL step: the flag flickers while a robot rests against a box at its target),
   the first-contact step under each, and unstable resets.
   Envs reset as unstable under either dt are left out of the comparison from that step on.
   Context, not part of the rule (--no-context drops the extra runs):
   - `one_step`: the same envs teacher-forced, one HL step at a time: before each step the other
     dt's env is loaded with the dt 0.01 env's full state and takes the same command; the one-step
     object error (m; relative to the step's travel on pushing steps), yaw and robot errors and
     contact agreement: the transition error a learnt dynamics model would see, free of the open
     loop's divergence. Also for dt 0.005, to show dt 0.01's own discretisation error.
   - two more open-loop rows: the same replay under dt 0.005, and under dt 0.01 with the commands
     perturbed by +-1e-3 (the noise floor: how far a 20 s open-loop contact-rich replay diverges from
     a change far below any dt effect; where it already breaks the tolerance, the open-loop test
     cannot tell a dt effect from chaos).
2. Closed loop: the scripted pusher runs on its own under each dt, --episodes (128) episodes (one per
   env, same seed under both dts); success = extras["success"] at the episode's last step (the
   object within the task's success_threshold of its target), unstable envs count as failures.
3. DR stress: random commands uniform in task.command_limits (the same draws under both dts), 64 envs
   x 3 episodes with the task's randomisation as it is, and 16 envs x 3 episodes at each corner of
   its ranges (mass lo/hi x friction lo/hi; RandomizationSpec has no field for extremes, so the
   corners are degenerate ranges [v, v]). Counted: unstable resets (env.unstable_resets). Random
   commands seldom touch the box (~1 % of HL steps), so each configuration is also run under the
   scripted pusher (contact-rich, ~80 % of HL steps on the box tasks); the rule counts both.
4. Throughput: env transitions (HL steps of single envs) per second of PushEnv, 256 envs, nthread 1,
   random commands, after a warm-up, the two dts interleaved over repeats (median), and the ratio
   0.02 / 0.01.

Decision rule (printed per task and overall): adopt dt 0.02 only if, for every task,
- open-loop final displacement: the 90th percentile of |d_0.02 - d_0.01| / d_0.01 over envs whose box
  moved > 0.05 m is <= 5 %, or the 90th percentile of |d_0.02 - d_0.01| over all envs is <= 2 cm;
- contact agreement per HL step >= 98 %;
- scripted closed-loop success within 3 points of dt 0.01 (|s_0.02 - s_0.01| <= 0.03);
- zero extra unstable resets (dt 0.02 has no more than dt 0.01 in each of parts 1, 2, 3);
- the initial observations under both dts are identical.
Throughput is reported, not judged: it is the reason to ask, not evidence that the physics holds.

Run (from the repository root):
    .venv/bin/python experiments/throughput/substeps.py                 # all tasks, default sizes
    .venv/bin/python experiments/throughput/substeps.py --quick         # smoke check, tiny sizes
    .venv/bin/python experiments/throughput/substeps.py --tasks cart --json /tmp/substeps.json
`main(argv)` returns the result dict (also written by --json). A hidden `--candidate-dt` replaces
0.02 (the test compares 0.01 with itself: every gap must be exactly 0 and every agreement 1).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from typing import Any

import numpy as np
import torch

from caiman.catalog import Catalog
from caiman.sim.env import PushEnv
from caiman.sim.layout import STATE
from caiman.sim.scripted import ScriptedPusher
from caiman.spec import TaskSpec

TASKS = ("single_object", "single_wall", "multi_wall", "cart", "single_wall_random_target")
BASE_DT = 0.01
CANDIDATE_DT = 0.02
REFERENCE_DT = 0.005
NOISE = 1e-3  # command perturbation of the noise-floor replay (m/s, rad/s)
MOVED_M = 0.05
MOVING_M = 0.01  # box travel in one HL step (0.05 m/s) that marks a pushing step (context metric)
# the decision rule
REL_TOL = 0.05
ABS_TOL_M = 0.02
CONTACT_AGREEMENT = 0.98
SUCCESS_POINTS = 0.03


# ----------------------------------------------------------------------------- helpers


def with_dt(task: TaskSpec, dt: float) -> TaskSpec:
    """The task at physics_dt `dt`, validated as a YAML would be. If dt does not divide ll_dt, ll_dt
    becomes dt (the planar low level is a MuJoCo actuator: ll_dt only has to be consistent)."""
    if task.robot != "planar":
        raise ValueError(f"task {task.name}: robot {task.robot} runs at its own timestep, not physics_dt")
    data = task.model_dump()
    try:
        return TaskSpec.model_validate({**data, "physics_dt": dt})
    except ValueError:
        return TaskSpec.model_validate({**data, "physics_dt": dt, "ll_dt": dt})


def stats(x: np.ndarray) -> dict[str, float]:
    """median, p90, max of a 1-d array (NaN when empty)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return {"median": math.nan, "p90": math.nan, "max": math.nan, "n": 0}
    return {
        "median": float(np.median(x)),
        "p90": float(np.percentile(x, 90)),
        "max": float(x.max()),
        "n": int(x.size),
    }


def make_env(task: TaskSpec, n: int, seed: int, nthread: int) -> PushEnv:
    return PushEnv(task, n, seed=seed, nthread=nthread)


# ----------------------------------------------------------------------------- 1. open loop


def rollout(env: PushEnv, steps: int, commands: torch.Tensor | None = None, policy=None) -> dict:
    """One episode: object xy (steps + 1, N, 2), contact and unstable (steps, N), commands (steps, N, 3)."""
    obs = env.get_observations()
    n = env.num_envs
    obj = np.empty((steps + 1, n, 2))
    obj[0] = obs["state"][:, STATE.object_xy].numpy()
    contact = np.zeros((steps, n), bool)
    unstable = np.zeros((steps, n), bool)
    cmds = []
    with torch.inference_mode():
        for t in range(steps):
            cmd = policy(obs) if commands is None else commands[t]
            cmds.append(cmd.clone())
            obs, _, _, extras = env.step(cmd)
            obj[t + 1] = extras["next_state"][:, STATE.object_xy].numpy()
            contact[t] = extras["contact"].numpy()
            unstable[t] = extras["unstable"].numpy()
    return {"object": obj, "contact": contact, "unstable": unstable, "commands": torch.stack(cmds)}


def first_contact(contact: np.ndarray) -> np.ndarray:
    """Per env, the first HL step with contact (-1: none)."""
    any_c = contact.any(axis=0)
    return np.where(any_c, contact.argmax(axis=0), -1)


def compare(base: dict, other: dict) -> dict[str, Any]:
    """Open-loop metrics of `other` against `base` (same initial states, same commands)."""
    steps, n = base["contact"].shape
    bad = base["unstable"] | other["unstable"]
    # valid[t, i]: neither run of env i has been reset as unstable up to and including step t
    valid = np.cumsum(bad, axis=0) == 0
    ok = valid[-1]
    d_b = np.linalg.norm(base["object"][-1] - base["object"][0], axis=1)
    d_o = np.linalg.norm(other["object"][-1] - other["object"][0], axis=1)
    diff = np.abs(d_o - d_b)
    moved = ok & (d_b > MOVED_M)
    rel = diff[moved] / d_b[moved]
    gap = np.linalg.norm(other["object"][1:] - base["object"][1:], axis=2)  # (steps, N)
    agree = base["contact"] == other["contact"]
    # pushing steps: the box moved > MOVING_M in this HL step under the base dt (resting touches excluded)
    pushing = valid & (np.linalg.norm(np.diff(base["object"], axis=0), axis=2) > MOVING_M)
    fc_b, fc_o = first_contact(base["contact"]), first_contact(other["contact"])
    both = ok & (fc_b >= 0) & (fc_o >= 0)
    return {
        "envs_compared": int(ok.sum()),
        "envs_moved": int(moved.sum()),
        "displacement_base_m": stats(d_b[ok]),
        "displacement_other_m": stats(d_o[ok]),
        "displacement_diff_m": stats(diff[ok]),
        "displacement_diff_rel": stats(rel),
        "position_gap_end_m": stats(gap[-1][ok]),
        "position_gap_max_over_episode_m": float(gap[valid].max()) if valid.any() else math.nan,
        "contact_agreement": float(agree[valid].mean()) if valid.any() else math.nan,
        "contact_agreement_pushing": float(agree[pushing].mean()) if pushing.any() else math.nan,
        "pushing_env_steps": int(pushing.sum()),
        "contact_rate_base": float(base["contact"][valid].mean()) if valid.any() else math.nan,
        "contact_rate_other": float(other["contact"][valid].mean()) if valid.any() else math.nan,
        "first_contact_envs_with_contact": int(both.sum()),
        "first_contact_only_one_dt": int((ok & ((fc_b >= 0) != (fc_o >= 0))).sum()),
        "first_contact_step_diff": stats(np.abs(fc_o[both] - fc_b[both])),
        "unstable_base": int(base["unstable"].sum()),
        "unstable_other": int(other["unstable"].sum()),
        "per_env": {
            "displacement_base_m": d_b.tolist(),
            "displacement_other_m": d_o.tolist(),
            "position_gap_end_m": gap[-1].tolist(),
            "compared": ok.tolist(),
        },
    }


def initial_obs_check(a: PushEnv, b: PushEnv) -> dict[str, Any]:
    oa, ob = a.get_observations(), b.get_observations()
    gaps = {k: float((oa[k] - ob[k]).abs().max()) for k in oa.keys()}  # noqa: SIM118 (TensorDict)
    return {"identical": all(g == 0.0 for g in gaps.values()), "max_abs_diff": gaps}


def open_loop(task: TaskSpec, dt: float, n: int, seed: int, nthread: int, context: bool) -> dict[str, Any]:
    base_task, other_task = with_dt(task, BASE_DT), with_dt(task, dt)
    steps = task.episode_steps
    env_b = make_env(base_task, n, seed, nthread)
    env_o = make_env(other_task, n, seed, nthread)
    init = initial_obs_check(env_b, env_o)
    base = rollout(env_b, steps, policy=ScriptedPusher(base_task))
    other = rollout(env_o, steps, commands=base["commands"])
    out: dict[str, Any] = {"physics_dt": dt, "initial_obs": init, "steps": steps, "envs": n}
    out["candidate"] = compare(base, other)
    if context:
        ref = rollout(make_env(with_dt(task, REFERENCE_DT), n, seed, nthread), steps, base["commands"])
        out["reference_dt"] = REFERENCE_DT
        out["reference"] = compare(base, ref)
        g = torch.Generator().manual_seed(seed + 7)
        noise = (torch.rand(base["commands"].shape, generator=g) * 2 - 1) * NOISE
        noisy = rollout(make_env(base_task, n, seed, nthread), steps, base["commands"] + noise)
        out["noise_floor_amplitude"] = NOISE
        out["noise_floor"] = compare(base, noisy)
    return out


def one_step(task: TaskSpec, dts: list[float], n: int, seed: int, nthread: int) -> dict[str, Any]:
    """Teacher-forced HL steps: the scripted pusher drives dt 0.01 envs for one episode; before each
    HL step every other dt's env is loaded with the dt 0.01 env's full state (physics, DR, buffers)
    and takes the same command. Measures the one-HL-step transition error, free of the open loop's
    chaotic divergence (what a learnt dynamics model sees)."""
    base_t = with_dt(task, BASE_DT)
    env_b = make_env(base_t, n, seed, nthread)
    others = {dt: make_env(with_dt(task, dt), n, seed, nthread) for dt in dts}
    pusher = ScriptedPusher(base_t)
    obs = env_b.get_observations()
    acc: dict[float, dict[str, list]] = {
        dt: {k: [] for k in ("err", "yaw", "robot", "agree", "pushing", "step", "unstable")} for dt in dts
    }
    base_unstable = 0
    with torch.inference_mode():
        for _ in range(task.episode_steps):
            cmd = pusher(obs)
            sd = env_b.state_dict()
            start = env_b.object_pose()
            obs, _, _, xb = env_b.step(cmd)
            sb = xb["next_state"].numpy().astype(np.float64)
            ub = xb["unstable"].numpy()
            base_unstable += int(ub.sum())
            step_b = np.linalg.norm(sb[:, STATE.object_xy] - start[:, :2], axis=1)
            for dt, env in others.items():
                env.load_state_dict(sd)
                _, _, _, xo = env.step(cmd)
                so = xo["next_state"].numpy().astype(np.float64)
                uo = xo["unstable"].numpy()
                ok = ~(ub | uo)
                a = acc[dt]
                a["err"].append(
                    np.linalg.norm(so[ok][:, STATE.object_xy] - sb[ok][:, STATE.object_xy], axis=1)
                )
                dyaw = so[ok, STATE.object_yaw] - sb[ok, STATE.object_yaw]
                a["yaw"].append(np.abs((dyaw + np.pi) % (2 * np.pi) - np.pi))
                a["robot"].append(
                    np.linalg.norm(so[ok][:, STATE.robot_xy] - sb[ok][:, STATE.robot_xy], axis=1)
                )
                a["agree"].append((xo["contact"].numpy() == xb["contact"].numpy())[ok])
                a["step"].append(step_b[ok])
                a["pushing"].append(step_b[ok] > MOVING_M)
                a["unstable"].append(int(uo.sum()))
    out: dict[str, Any] = {"envs": n, "steps": task.episode_steps, "unstable_base": base_unstable}
    for dt, a in acc.items():
        err, yaw, step = (np.concatenate(a[k]) for k in ("err", "yaw", "step"))
        agree, push = np.concatenate(a["agree"]), np.concatenate(a["pushing"])
        out[str(dt)] = {
            "object_step_error_m": stats(err),
            "object_step_error_rel_pushing": stats(err[push] / step[push]),
            "object_yaw_step_error_pushing_rad": stats(yaw[push]),
            "robot_step_error_m": stats(np.concatenate(a["robot"])),
            "contact_agreement": float(agree.mean()) if agree.size else math.nan,
            "contact_agreement_pushing": float(agree[push].mean()) if push.any() else math.nan,
            "pushing_env_steps": int(push.sum()),
            "unstable": int(sum(a["unstable"])),
        }
    return out


# ----------------------------------------------------------------------------- 2. closed loop


def closed_loop(task: TaskSpec, episodes: int, seed: int, nthread: int) -> dict[str, Any]:
    """The scripted pusher on its own for one episode per env; success at the episode's last step."""
    env = make_env(task, episodes, seed, nthread)
    pusher = ScriptedPusher(task)
    obs = env.get_observations()
    unstable = np.zeros(episodes, bool)
    with torch.inference_mode():
        for _ in range(task.episode_steps):
            obs, _, _, extras = env.step(pusher(obs))
            unstable |= extras["unstable"].numpy()
    # the last step: every env that was never reset times out here
    timeouts = extras["time_outs"].numpy()
    success = extras["success"].numpy() & timeouts & ~unstable
    dist = extras["final_distance"].numpy()
    return {
        "episodes": episodes,
        "success": float(success.mean()),
        "final_distance_median_m": float(np.median(dist[~unstable])) if (~unstable).any() else math.nan,
        "unstable": int(env.unstable_resets),
        "per_env_success": success.tolist(),
    }


# ----------------------------------------------------------------------------- 3. DR stress


def dr_configs(task: TaskSpec) -> dict[str, TaskSpec]:
    """The task's randomisation as it is, and each corner of its mass x friction ranges."""
    r = task.randomization
    out = {"as_is": task}
    masses = list(r.object_mass) if r.object_mass else [None]
    frictions = list(r.object_friction) if r.object_friction else [None]
    if r.object_mass is None and r.object_friction is None:
        return out
    for mi, m in zip(("lo", "hi"), masses, strict=False):
        for fi, f in zip(("lo", "hi"), frictions, strict=False):
            rnd = {
                "object_mass": None if m is None else (m, m),
                "object_friction": None if f is None else (f, f),
            }
            name = f"mass_{mi if m is not None else 'nom'}_friction_{fi if f is not None else 'nom'}"
            out[name] = TaskSpec.model_validate({**task.model_dump(), "randomization": rnd})
    return out


def random_commands(task: TaskSpec, steps: int, n: int, seed: int) -> torch.Tensor:
    lim = np.array([task.command_limits.vx, task.command_limits.vy, task.command_limits.wz])
    c = np.random.default_rng(seed).uniform(-lim, lim, (steps, n, 3))
    return torch.from_numpy(c.astype(np.float32))


def dr_stress(
    task: TaskSpec, dt: float, n: int, episodes: int, corner_envs: int, seed: int, nthread: int
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, cfg in dr_configs(task).items():
        envs = n if name == "as_is" else corner_envs
        steps = episodes * task.episode_steps
        row: dict[str, Any] = {"envs": envs, "episodes": episodes}
        for drive in ("random", "scripted"):
            cfg_dt = with_dt(cfg, dt)
            env = make_env(cfg_dt, envs, seed, nthread)
            cmds = random_commands(task, steps, envs, seed + 1)
            pusher = ScriptedPusher(cfg_dt)
            obs, contact = env.get_observations(), 0.0
            with torch.inference_mode():
                for t in range(steps):
                    obs, _, _, extras = env.step(cmds[t] if drive == "random" else pusher(obs))
                    contact += float(extras["contact"].float().mean())
            prefix = "" if drive == "random" else "scripted_"
            row[prefix + "unstable"] = int(env.unstable_resets)
            row[prefix + "contact_rate"] = contact / steps
        out[name] = row
    rows = [v for v in out.values() if isinstance(v, dict)]
    out["unstable_total"] = sum(v["unstable"] + v["scripted_unstable"] for v in rows)
    return out


# ----------------------------------------------------------------------------- 4. throughput


def throughput(
    task: TaskSpec, dts: tuple[float, float], n: int, steps: int, warmup: int, repeats: int, seed: int
) -> dict[str, Any]:
    envs = {dt: make_env(with_dt(task, dt), n, seed, 1) for dt in dts}
    cmds = random_commands(task, 16, n, seed)
    rates: dict[float, list[float]] = {dt: [] for dt in dts}
    k = 0
    for env in envs.values():
        for i in range(warmup):
            env.step(cmds[i % 16])
    for _ in range(repeats):
        for dt, env in envs.items():  # interleaved: load from other processes hits both alike
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(cmds[k % 16])
                k += 1
            rates[dt].append(n * steps / (time.perf_counter() - t0))
    med = {dt: statistics.median(r) for dt, r in rates.items()}
    return {
        "envs": n,
        "nthread": 1,
        "steps_per_repeat": steps,
        "repeats": repeats,
        "hl_steps_per_s": {str(dt): med[dt] for dt in dts},
        "all_rates": {str(dt): rates[dt] for dt in dts},
        "ratio": med[dts[1]] / med[dts[0]],
    }


# ----------------------------------------------------------------------------- verdict


def verdict(r: dict[str, Any]) -> dict[str, Any]:
    c = r["open_loop"]["candidate"]
    rel_p90, abs_p90 = c["displacement_diff_rel"]["p90"], c["displacement_diff_m"]["p90"]
    rel_ok = c["envs_moved"] > 0 and rel_p90 <= REL_TOL
    base_s, cand_s = r["closed_loop"]["base"], r["closed_loop"]["candidate"]
    checks = {
        "initial_obs_identical": bool(r["open_loop"]["initial_obs"]["identical"]),
        "displacement": bool(rel_ok or abs_p90 <= ABS_TOL_M),
        "contact_agreement": bool(c["contact_agreement"] >= CONTACT_AGREEMENT),
        "closed_loop_success": bool(abs(cand_s["success"] - base_s["success"]) <= SUCCESS_POINTS + 1e-9),
        "no_extra_unstable": bool(
            c["unstable_other"] <= c["unstable_base"]
            and cand_s["unstable"] <= base_s["unstable"]
            and r["dr_stress"]["candidate"]["unstable_total"] <= r["dr_stress"]["base"]["unstable_total"]
        ),
    }
    return {"checks": checks, "adopt": all(checks.values())}


# ----------------------------------------------------------------------------- table


def _f(x: float, fmt: str) -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def format_table(result: dict[str, Any]) -> str:
    cand = result["candidate_dt"]
    lines = [
        f"physics_dt {cand} vs {BASE_DT} (open loop: replay of the dt {BASE_DT} scripted commands)",
        "",
        f"{'task':<26} {'row':<10} {'disp01 med':>10} {'|dd| med':>9} {'|dd| p90':>9} {'|dd| max':>9} "
        f"{'rel p90':>8} {'moved':>5} {'gap end med':>11} {'gap end max':>11} {'contact agr':>11} {'agr push':>8} "
        f"{'1st-c dmax':>10} {'unst 01/x':>9}",
    ]
    for name, r in result["tasks"].items():
        ol = r["open_loop"]
        rows = [(f"dt {cand}", ol["candidate"])]
        if "reference" in ol:
            rows += [(f"dt {ol['reference_dt']}", ol["reference"]), ("noise", ol["noise_floor"])]
        for label, c in rows:
            lines.append(
                f"{name:<26} {label:<10} {_f(c['displacement_base_m']['median'], '.3f'):>10} "
                f"{_f(c['displacement_diff_m']['median'], '.4f'):>9} {_f(c['displacement_diff_m']['p90'], '.4f'):>9} "
                f"{_f(c['displacement_diff_m']['max'], '.4f'):>9} {_f(c['displacement_diff_rel']['p90'], '.2%'):>8} "
                f"{c['envs_moved']:>5} {_f(c['position_gap_end_m']['median'], '.4f'):>11} "
                f"{_f(c['position_gap_end_m']['max'], '.4f'):>11} {_f(c['contact_agreement'], '.4f'):>11} "
                f"{_f(c['contact_agreement_pushing'], '.4f'):>8} "
                f"{_f(c['first_contact_step_diff']['max'], '.0f'):>10} "
                f"{c['unstable_base']:>4}/{c['unstable_other']:<4}"
            )
        if not ol["initial_obs"]["identical"]:
            lines.append(f"{name:<26} INITIAL OBS DIFFER: {ol['initial_obs']['max_abs_diff']}")
    lines += [
        "",
        "one HL step from the same state (teacher-forced; context, not in the rule):",
        f"{'task':<26} {'row':<10} {'err med':>8} {'err p90':>8} {'err max':>8} {'rel p90 push':>12} "
        f"{'yaw p90':>8} {'robot p90':>9} {'contact agr':>11} {'agr push':>8} {'unst 01/x':>9}",
    ]
    for name, r in result["tasks"].items():
        os_ = r["one_step"]
        for key, c in os_.items():
            if not isinstance(c, dict):
                continue
            e = c["object_step_error_m"]
            lines.append(
                f"{name:<26} {'dt ' + key:<10} {_f(e['median'], '.4f'):>8} {_f(e['p90'], '.4f'):>8} "
                f"{_f(e['max'], '.4f'):>8} {_f(c['object_step_error_rel_pushing']['p90'], '.2%'):>12} "
                f"{_f(c['object_yaw_step_error_pushing_rad']['p90'], '.4f'):>8} "
                f"{_f(c['robot_step_error_m']['p90'], '.4f'):>9} {_f(c['contact_agreement'], '.4f'):>11} "
                f"{_f(c['contact_agreement_pushing'], '.4f'):>8} {os_['unstable_base']:>4}/{c['unstable']:<4}"
            )
    lines += [
        "",
        f"{'task':<26} {'succ 0.01':>9} {'succ x':>7} {'unst cl 01/x':>12} {'DR unst 01/x':>12} "
        f"{'HL/s 0.01':>10} {'HL/s x':>9} {'ratio':>6}  verdict",
    ]
    for name, r in result["tasks"].items():
        cl, dr, tp, v = r["closed_loop"], r["dr_stress"], r["throughput"], r["verdict"]
        hl = tp["hl_steps_per_s"]
        failed = [k for k, ok in v["checks"].items() if not ok]
        lines.append(
            f"{name:<26} {cl['base']['success']:>9.3f} {cl['candidate']['success']:>7.3f} "
            f"{cl['base']['unstable']:>6}/{cl['candidate']['unstable']:<5} "
            f"{dr['base']['unstable_total']:>6}/{dr['candidate']['unstable_total']:<5} "
            f"{hl[str(BASE_DT)]:>10.0f} {hl[str(cand)]:>9.0f} {tp['ratio']:>6.2f}  "
            + ("ADOPT" if v["adopt"] else "REJECT (" + ", ".join(failed) + ")")
        )
    lines += [
        "",
        f"rule: p90 rel |dd| <= {REL_TOL:.0%} (moved > {MOVED_M} m) or p90 |dd| <= {ABS_TOL_M} m; contact "
        f"agreement >= {CONTACT_AGREEMENT:.0%}; closed-loop success within {SUCCESS_POINTS * 100:.0f} points; "
        "no extra unstable resets; identical initial obs.",
        f"overall: {'ADOPT' if result['adopt'] else 'REJECT'} physics_dt {cand}",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), help="task names (default: all five)")
    p.add_argument("--envs", type=int, default=None, help="envs of the open loop and DR stress (64)")
    p.add_argument("--episodes", type=int, default=None, help="closed-loop scripted episodes (128)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="write every number to this file")
    p.add_argument("--quick", action="store_true", help="tiny sizes: a smoke check, not a measurement")
    p.add_argument("--nthread", type=int, default=os.cpu_count() or 1, help="threads (parts 1-3)")
    p.add_argument("--no-context", action="store_true", help="skip the dt 0.005 and noise-floor rows")
    p.add_argument("--candidate-dt", type=float, default=CANDIDATE_DT, help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    a = parse(argv)
    q = a.quick
    envs = a.envs or (8 if q else 64)
    episodes = a.episodes or (8 if q else 128)
    sizes = {
        "open_loop_envs": envs,
        "closed_loop_episodes": episodes,
        "dr_envs": envs,
        "dr_corner_envs": max(2, envs // 4),
        "dr_episodes": 1 if q else 3,
        "throughput_envs": 32 if q else 256,
        "throughput_steps": 10 if q else 100,
        "throughput_warmup": 3 if q else 20,
        "throughput_repeats": 2 if q else 3,
    }
    cand = a.candidate_dt
    catalog = Catalog()
    result: dict[str, Any] = {
        "base_dt": BASE_DT,
        "candidate_dt": cand,
        "seed": a.seed,
        "quick": q,
        "sizes": sizes,
        "rule": {
            "rel_tol": REL_TOL,
            "abs_tol_m": ABS_TOL_M,
            "moved_m": MOVED_M,
            "contact_agreement": CONTACT_AGREEMENT,
            "success_points": SUCCESS_POINTS,
        },
        "tasks": {},
    }
    for name in a.tasks:
        t0 = time.perf_counter()
        task = catalog.task(name)
        base_t, cand_t = with_dt(task, BASE_DT), with_dt(task, cand)
        r: dict[str, Any] = {"ll_dt": {str(BASE_DT): base_t.ll_dt, str(cand): cand_t.ll_dt}}
        r["open_loop"] = open_loop(task, cand, envs, a.seed, a.nthread, context=not a.no_context)
        dts = [cand] + ([] if a.no_context else [REFERENCE_DT])
        r["one_step"] = one_step(task, dts, envs, a.seed, a.nthread)
        r["closed_loop"] = {
            "base": closed_loop(base_t, episodes, a.seed, a.nthread),
            "candidate": closed_loop(cand_t, episodes, a.seed, a.nthread),
        }
        dr = (sizes["dr_envs"], sizes["dr_episodes"], sizes["dr_corner_envs"], a.seed, a.nthread)
        r["dr_stress"] = {"base": dr_stress(task, BASE_DT, *dr), "candidate": dr_stress(task, cand, *dr)}
        r["throughput"] = throughput(
            task,
            (BASE_DT, cand),
            sizes["throughput_envs"],
            sizes["throughput_steps"],
            sizes["throughput_warmup"],
            sizes["throughput_repeats"],
            a.seed,
        )
        r["verdict"] = verdict(r)
        r["seconds"] = time.perf_counter() - t0
        result["tasks"][name] = r
        print(f"[{name}: {r['seconds']:.0f} s]", file=sys.stderr, flush=True)
    result["adopt"] = all(r["verdict"]["adopt"] for r in result["tasks"].values())
    print(format_table(result))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1, allow_nan=True)
    return result


if __name__ == "__main__":
    main()
