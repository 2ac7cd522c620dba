"""Resolving the Go2 low-level policy, once, above the simulator, which then receives it loaded.

The policy is the TorchScript file named by CAIMAN_LOWLEVEL_POLICY, else the newest version of
`lowlevel-go2` in the MLflow registry (`load_lowlevel_policy`): the default profile's model only, since
a policy trained at another profile (e.g. `--profile smoke`) is registered as `lowlevel-go2-<profile>`
(caiman.spec.lowlevel.lowlevel_model_name) and `lowlevel-go2` versions tagged with another
`caiman.profile` (from stores written before that) are skipped. A training run pins the one it
starts with (`pin_lowlevel_policy`: a copy in its workdir) and resumes on that copy. The spec is the
run's spec.json: beside the file, as `caiman lowlevel train` and the pin leave it, or the registered
version's run artifact; else the built-in registry/lowlevel/<robot>.yaml.

Every result is a caiman.sim.lowlevel.go2_policy.Go2Policy (module, spec, source): orchestration hands it to
the trainer, which passes the same object to its training env, every evaluation and every GIF, and
the CLI commands that build a Go2 env outside a run (render, play, probe, bench robot) use it too.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import torch
from pydantic import ValidationError

from caiman.errors import SpecError, from_validation_error
from caiman.lowlevel_catalog import load_lowlevel
from caiman.sim.lowlevel.go2_policy import TRAIN_HINT, Go2Policy, load_policy
from caiman.spec import TaskSpec
from caiman.spec.lowlevel import LowLevelSpec, lowlevel_model_name
from caiman.track.models import model_version, resolve_lowlevel
from caiman.track.store import tracking_uri

POLICY_ENV = "CAIMAN_LOWLEVEL_POLICY"

PINNED_POLICY = "policy.pt"
PINNED_SPEC = "spec.json"
PINNED_SOURCE = "source.txt"


def pin_lowlevel_policy(folder: Path) -> Path:
    """The LL policy a run keeps for its whole life: `folder/policy.pt` (with its spec.json and a
    source.txt saying where it came from). The first call copies the one `load_lowlevel_policy` finds
    there; later calls (a resumed run) return the copy, so a newer registered version or another
    CAIMAN_LOWLEVEL_POLICY never changes a run halfway."""
    pinned = folder / PINNED_POLICY
    if pinned.is_file():
        return pinned
    policy, spec, source = load_lowlevel_policy()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / PINNED_SPEC).write_text(spec.model_dump_json(indent=2))
    (folder / PINNED_SOURCE).write_text(source + "\n")
    tmp = folder / (PINNED_POLICY + ".tmp")
    torch.jit.save(policy, str(tmp))
    os.replace(tmp, pinned)  # last: a run killed while pinning pins again
    return pinned


def load_pinned_policy(file: Path) -> Go2Policy:
    """(policy, spec, source) of a file `pin_lowlevel_policy` wrote."""
    note = file.with_name(PINNED_SOURCE)
    origin = note.read_text().strip() if note.is_file() else "unknown"
    return Go2Policy(load_policy(file, str(file)), spec_beside(file), f"{origin} (pinned at {file})")


def run_lowlevel_policy(task: TaskSpec, folder: Path) -> Go2Policy | None:
    """The LL policy of a training run whose work folder pins it in `folder` (pinning it the first
    time), loaded from the pinned copy; None for a robot without one (the planar base)."""
    if task.robot != "go2":
        return None
    return load_pinned_policy(pin_lowlevel_policy(folder))


def lowlevel_policy_for(task: TaskSpec) -> Go2Policy | None:
    """The LL policy for a Go2 env built outside a run (`load_lowlevel_policy`); None for the planar base."""
    return load_lowlevel_policy() if task.robot == "go2" else None


def load_lowlevel_policy() -> Go2Policy:
    """(policy, the LowLevelSpec it was trained with, where it came from); see the module docstring.

    A missing or unloadable policy is one SpecError line that names the command that trains one.
    """
    path = os.environ.get(POLICY_ENV)
    if path:
        file = Path(path)
        if not file.is_file():
            raise SpecError(
                POLICY_ENV, f"{path}: no such file (a TorchScript low-level policy); {TRAIN_HINT}"
            )
        return Go2Policy(load_policy(file, str(file)), spec_beside(file), str(file))
    try:
        version, file = resolve_lowlevel("go2", "latest", "default")  # never a smoke-profile policy
    except SpecError as err:
        raise SpecError(
            "robot go2", f"no low-level policy: {POLICY_ENV} is not set and {err.message}"
        ) from None
    name = lowlevel_model_name("go2", "default")
    source = f"{name} version {version}"
    return Go2Policy(load_policy(file, source), registered_spec(name, version, file), source)


def _read_spec(file: Path) -> LowLevelSpec:
    try:
        return LowLevelSpec.model_validate(json.loads(file.read_text()))
    except ValidationError as err:
        raise from_validation_error(str(file), err) from None
    except ValueError as err:
        raise SpecError(str(file), f"not a low-level spec ({err})") from None


def spec_beside(policy: Path, robot: str = "go2") -> LowLevelSpec:
    """The spec.json that `caiman lowlevel train` writes beside policy.pt, else the built-in spec."""
    file = policy.with_name("spec.json")
    return _read_spec(file) if file.is_file() else load_lowlevel(robot)


def registered_spec(name: str, version: str, policy: Path) -> LowLevelSpec:
    """The spec.json of a registered LL version's run, else the built-in spec (with a warning)."""
    import mlflow  # slow to import: only when a registered version is asked for

    robot, _, profile = name.removeprefix("lowlevel-").partition("-")  # lowlevel-<robot>[-<profile>]
    builtin = f"registry/lowlevel/{robot}.yaml" + (f" (profile {profile})" if profile else "")
    try:
        mv = model_version(name, version)
        local = mlflow.artifacts.download_artifacts(
            run_id=mv.run_id,
            artifact_path="spec.json",
            dst_path=str(policy.parent),
            tracking_uri=tracking_uri(),
        )
    except Exception as err:  # noqa: BLE001 - any store failure: fall back, but say so
        warnings.warn(
            f"{name} version {version}: no spec.json in its run ({type(err).__name__}); "
            f"assuming the built-in {builtin}",
            stacklevel=3,
        )
        return load_lowlevel(robot, profile or None)
    return _read_spec(Path(local))
