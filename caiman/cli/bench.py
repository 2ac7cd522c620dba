"""`caiman bench` (env, robot, train, cai) and `caiman probe` (task): measurements, no learning runs."""

from __future__ import annotations

from typing import Annotated

import typer

from caiman.cli.common import State, _int_list
from caiman.cli.options import SetOpt
from caiman.errors import SpecError
from caiman.overrides import parse_set_args

bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks: ratios measured side by side in one run.")


@bench_app.command("env")
def bench_env_cmd(
    num_envs: Annotated[str, typer.Option("--num-envs", help="comma-separated env counts")] = "64,256,1024",
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    task: Annotated[str, typer.Option("--task")] = "single_object",
    backend: Annotated[str, typer.Option("--backend", help="mujoco | warp")] = "mujoco",
    device: Annotated[str, typer.Option("--device", help="cpu | cuda (warp only)")] = "cpu",
) -> None:
    """HL steps/s of the env, of raw batched physics and of a naive per-env loop; their ratios.
    With --backend warp: the MuJoCo Warp env and its physics on --device, beside the C env."""
    import json

    from caiman.sim.backend import check_available

    check_available(
        backend, device, ("--backend", "--device")
    )  # unknown names, a missing extra or GPU: one line
    counts, spec = _int_list(num_envs, "--num-envs"), State.catalog().task(task)
    if backend == "warp":
        from caiman.bench.env_warp import bench_env_warp, format_bench_warp

        result = bench_env_warp(counts, spec, device=device)
        typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench_warp(result, device))
        return
    from caiman.bench.env import bench_env, format_bench

    result = bench_env(counts, task=spec)
    typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench(result))


@bench_app.command("robot")
def bench_robot_cmd(
    num_envs: Annotated[str, typer.Option("--num-envs", help="comma-separated env counts")] = "16,64",
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    task: Annotated[str, typer.Option("--task")] = "single_object",
) -> None:
    """HL steps/s of a task with the Go2 (its LL policy at 50 Hz) and with the planar base; their ratio."""
    import json

    from caiman.bench.robot import bench_robot, format_bench_robot
    from caiman.orchestrate.lowlevel_policy import load_lowlevel_policy

    counts = _int_list(num_envs, "--num-envs")
    spec = State.catalog().task(task)
    policy = load_lowlevel_policy()  # a missing policy: one line naming `caiman lowlevel train`
    result = bench_robot(counts, spec, lowlevel_policy=policy)
    typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench_robot(result, policy.source))


@bench_app.command("train")
def bench_train_cmd(
    num_envs: Annotated[str, typer.Option("--num-envs", help="comma-separated env counts")] = "128,1024,4096",
    iterations: Annotated[int, typer.Option("--iterations", min=1, help="timed iterations")] = 3,
    warmup: Annotated[int, typer.Option("--warmup", min=0, help="untimed iterations first")] = 2,
    task: Annotated[str, typer.Option("--task")] = "single_wall",
    method: Annotated[str, typer.Option("--method")] = "caiman",
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    set_: SetOpt = None,
) -> None:
    """Seconds per training iteration of the paper profile (evaluation amortised at its schedule) and
    the share of each phase: physics, policy, CAI, observations/rewards, dynamics, PPO, evaluation."""
    import json

    from caiman.bench.train import bench_train, format_bench_train

    State.catalog().task(task), State.catalog().method(method)  # unknown names: one line
    result = bench_train(
        _int_list(num_envs, "--num-envs"),
        iterations=iterations,
        warmup=warmup,
        task=task,
        method=method,
        sets=parse_set_args(set_ or []),
    )
    typer.echo(json.dumps(result, sort_keys=True) if as_json else format_bench_train(result))


@bench_app.command("cai")
def bench_cai_cmd(
    num_envs: Annotated[int, typer.Option("--num-envs", min=1)] = 256,
    iterations: Annotated[int, typer.Option("--iterations", min=1)] = 6,
    set_: SetOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
) -> None:
    """The share of one training iteration spent on CAI (estimate + dynamics training), with the
    dynamics model training in every timed iteration (or a note saying why it cannot)."""
    import json

    from caiman.bench.train import bench_cai

    result = bench_cai(num_envs=num_envs, iterations=iterations, sets=parse_set_args(set_ or []))
    if as_json:
        typer.echo(json.dumps(result, sort_keys=True))
    else:
        typer.echo(
            f"num_envs={result['num_envs']}: cai_share={result['cai_share']:.3f} "
            f"(CAI estimate {result['cai_estimate_s'] * 1e3:.1f} ms + dynamics training "
            f"{result['dynamics_train_s'] * 1e3:.1f} ms of {result['iteration_s'] * 1e3:.0f} ms per iteration, "
            f"median of {result['iterations']})" + (f"; {result['note']}" if result.get("note") else "")
        )


probe_app = typer.Typer(no_args_is_help=True, help="Method-agnostic probes: no learning, scripted policies.")


@probe_app.command("task")
def probe_task_cmd(
    task: Annotated[str, typer.Argument(help="task name")],
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
    rel_error: Annotated[
        float, typer.Option("--rel-error", min=0.001, max=1.0, help="target relative standard error")
    ] = 0.1,
    batch: Annotated[int, typer.Option("--batch", min=1, help="episodes per batch (parallel envs)")] = 256,
    max_episodes: Annotated[
        int, typer.Option("--max-episodes", min=1, help="episodes at most per estimate")
    ] = 65536,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="task override, e.g. task.success_threshold=0.5")
    ] = None,
) -> None:
    """The scripted pusher's success, the wall-blind pusher's and the random-direction pusher's
    discovery rate (share of steps at the target) on TASK; keys scripted_success, discovery_rate."""
    import json

    from caiman.orchestrate.lowlevel_policy import lowlevel_policy_for
    from caiman.overrides import apply, split_by_section
    from caiman.sim.probe import format_probe, probe_task

    parts = split_by_section(parse_set_args(set_ or []), "--set")
    if parts["method"] or parts["train"]:
        raise SpecError("--set", "a task probe takes task.* overrides only (no method or training)")
    spec = apply(State.catalog().task(task), parts["task"], "--set", "task")
    result = probe_task(
        spec,
        rel_error=rel_error,
        batch=batch,
        max_episodes=max_episodes,
        seed=seed,
        lowlevel_policy=lowlevel_policy_for(spec),
    )
    typer.echo(json.dumps(result.as_dict(), sort_keys=True) if as_json else format_probe(result))


@probe_app.command("arena")
def probe_arena_cmd(
    task: Annotated[str, typer.Argument(help="task name")],
    spare: Annotated[
        float, typer.Option("--spare", min=0.0, help="margin beyond the path on every side (m)")
    ] = 1.3,
    episodes: Annotated[int, typer.Option("--episodes", min=1, help="scripted episodes to run")] = 128,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object")] = False,
) -> None:
    """The box the scripted pusher's object path and the target span on TASK, and an arena (object
    out-of-bounds termination) that holds it with SPARE metres to spare; the task's own arena is
    ignored while probing."""
    import json
    from dataclasses import asdict

    from caiman.sim.probe import format_arena, probe_arena

    spec = State.catalog().task(task)
    if spec.robot != "planar":
        raise SpecError("TASK", f"the arena probe drives the planar robot only, not {spec.robot!r}")
    result = probe_arena(spec, spare=spare, episodes=episodes, seed=seed)
    typer.echo(json.dumps(asdict(result), sort_keys=True) if as_json else format_arena(result))
