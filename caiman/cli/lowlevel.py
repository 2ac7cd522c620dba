"""`caiman lowlevel` (train, eval, report): the legged low level's velocity-tracking policy."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from caiman.cli.common import _fmt_s
from caiman.cli.options import SetOpt
from caiman.errors import SpecError
from caiman.overrides import parse_set_args

lowlevel_app = typer.Typer(no_args_is_help=True, help="The legged low level: a velocity-tracking policy.")
RobotOpt = Annotated[str, typer.Option("--robot", help="robot with a spec in registry/lowlevel/")]
LLProfileOpt = Annotated[
    str,
    typer.Option(
        "--profile",
        "-p",
        help="profile the policy was trained at (other than default: lowlevel-ROBOT-PROFILE)",
    ),
]


@lowlevel_app.command("train")
def lowlevel_train(
    robot: RobotOpt = "go2",
    profile: Annotated[str | None, typer.Option("--profile", "-p", help="a profile of the spec file")] = None,
    set_: SetOpt = None,
    threads: Annotated[int, typer.Option("--threads", min=1, help="physics/torch threads")] = 1,
) -> None:
    """Train (or resume) the LL policy with rsl-rl PPO, tracked in MLflow, registered as lowlevel-ROBOT
    (another profile than default: lowlevel-ROBOT-PROFILE, which a Go2 run never picks up)."""
    from caiman.lowlevel.train import MlflowLowLevelSink, default_workdir, train_lowlevel
    from caiman.lowlevel_catalog import load_lowlevel
    from caiman.orchestrate.checkpoints import CHECKPOINT, intact_checkpoint
    from caiman.track.store import check_reachable

    spec = load_lowlevel(robot, profile, parse_set_args(set_ or []))
    check_reachable()
    sink = MlflowLowLevelSink.open(spec)
    started = time.time()

    def progress(it: int, metrics: dict[str, float]) -> None:
        if it % 10 == 0 or it == spec.train.iterations:
            shown = {
                k: v for k, v in metrics.items() if k.startswith(("tracking/", "episode/", "reward/total"))
            }
            body = "  ".join(f"{k} {v:.3g}" for k, v in sorted(shown.items())[:6])
            typer.echo(f"{it}/{spec.train.iterations}  {body}  [{_fmt_s(time.time() - started)}]")

    try:
        workdir = default_workdir(spec)
        workdir.mkdir(parents=True, exist_ok=True)
        intact_checkpoint(sink, workdir)  # another machine, or a damaged file: the uploaded copy
        if (workdir / CHECKPOINT).exists():
            typer.echo(f"resuming from the checkpoint in {workdir}")
        result = train_lowlevel(spec, workdir, sink=sink, progress=progress, nthread=threads)
    except KeyboardInterrupt:
        sink.interrupt()
        raise
    except Exception as exc:
        sink.fail(f"{type(exc).__name__}: {exc}")
        raise
    line = f"FINISHED {spec.model_name} hash={spec.hash} run_id={sink.run_id} in {_fmt_s(result.wall_s)}"
    if result.evaluation is not None:
        ev = result.evaluation
        line += "  rms " + " ".join(f"{k}={v:.3f}" for k, v in ev.rms.items()) + f"  falls {ev.fall_rate:.3f}"
    typer.echo(line)


@lowlevel_app.command("eval")
def lowlevel_eval(
    robot: RobotOpt = "go2",
    alias: Annotated[str, typer.Option("--alias", help="registered version: latest or seed<k>")] = "latest",
    profile: LLProfileOpt = "default",
    policy: Annotated[Path | None, typer.Option("--policy", help="a TorchScript file instead")] = None,
    episodes: Annotated[int, typer.Option("--episodes", min=1, help="20 s episodes")] = 256,
    seconds: Annotated[float, typer.Option("--seconds", help="episode length (s)")] = 20.0,
    seed: Annotated[int, typer.Option("--seed", help="command sampling seed")] = 0,
    threads: Annotated[int, typer.Option("--threads", min=1)] = 1,
) -> None:
    """Tracking error RMS per command axis over random commands, and the fall rate, on flat ground."""
    from caiman.lowlevel.evaluate import evaluate_lowlevel
    from caiman.lowlevel_catalog import load_lowlevel
    from caiman.orchestrate.lowlevel_policy import registered_spec, spec_beside
    from caiman.spec.lowlevel import lowlevel_model_name
    from caiman.track.models import resolve_lowlevel

    load_lowlevel(robot, profile)  # an unknown robot or profile: one line naming the known ones
    if policy is None:
        version, policy = resolve_lowlevel(robot, alias, profile)
        name = lowlevel_model_name(robot, profile)
        source = f"{name} version {version}"
        spec = registered_spec(name, version, policy)  # the spec it was trained with
    elif not policy.is_file():
        raise SpecError("--policy", f"no such file: {policy}")
    else:
        source = str(policy)
        spec = spec_beside(policy, robot)
    ev = evaluate_lowlevel(policy, spec, episodes, seconds, seed=seed, nthread=threads)
    typer.echo(f"{source}: {episodes} episodes of {seconds:g} s, fall rate {ev.fall_rate:.3f}")
    for axis in ev.rms:
        typer.echo(f"  {axis}: tracking RMS {ev.rms[axis]:.3f} (standing still: {ev.command_rms[axis]:.3f})")


@lowlevel_app.command("report")
def lowlevel_report(
    robot: RobotOpt = "go2",
    alias: Annotated[str, typer.Option("--alias", help="registered version: latest or seed<k>")] = "latest",
    profile: LLProfileOpt = "default",
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="folder (default: reports/lowlevel-ROBOT, other profiles reports/lowlevel-ROBOT-PROFILE)",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option("--force", help="replace a report in --out of another profile or of a better policy"),
    ] = False,
    episodes: Annotated[int, typer.Option("--episodes", min=1, help="evaluation episodes")] = 256,
    seconds: Annotated[float, typer.Option("--seconds", help="episode length (s)")] = 20.0,
    seed: Annotated[int, typer.Option("--seed", help="command sampling seed")] = 0,
    threads: Annotated[int, typer.Option("--threads", min=1)] = 1,
) -> None:
    """The registered policy, its training curves and a fresh evaluation against the targets, as a
    committable folder (policy.pt, spec.json, history.csv, eval.json, curves.png, README.md)."""
    from caiman.lowlevel.report import write_lowlevel_report
    from caiman.lowlevel_catalog import load_lowlevel

    load_lowlevel(robot, profile)
    readme = write_lowlevel_report(
        robot, out, alias, episodes, seconds, seed, threads, profile=profile, force=force
    )
    typer.echo(
        f"wrote {readme.parent}/ (README.md, policy.pt, spec.json, history.csv, eval.json, curves.png)"
    )
