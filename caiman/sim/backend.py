"""The physics backend of a run: caiman.sim.env.PushEnv (MuJoCo's C library) or
caiman.sim.warp.WarpPushEnv (MuJoCo Warp), chosen by train.backend and train.device.

warp is imported here only inside `make_env`, `check_available` probes for it without importing it:
nothing else in caiman loads warp unless a run asks for it.
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING

from caiman.errors import SpecError
from caiman.spec import TaskSpec
from caiman.spec.train import backend_conflict

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

BACKENDS = ("mujoco", "warp")
DEVICES = ("cpu", "cuda")


def check_available(
    backend: str = "mujoco",
    device: str = "cpu",
    fields: tuple[str, str] = ("train.backend", "train.device"),
) -> None:
    """Known names that fit together (spec.train.backend_conflict), then what the spec cannot know:
    whether this machine has the warp extra and a CUDA GPU. A SpecError naming the field (`fields`:
    the backend's and the device's names, a CLI's options say theirs) otherwise; called before any
    MLflow run is created, and by `make_env`."""
    bfield, dfield = fields
    if backend not in BACKENDS:
        raise SpecError(bfield, f"unknown backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    if device not in DEVICES:
        raise SpecError(dfield, f"unknown device {device!r}; allowed: {', '.join(DEVICES)}")
    conflict = backend_conflict(backend, device)  # the rule before what this machine lacks
    if conflict is not None:
        raise SpecError(dfield, conflict)
    if backend == "warp" and importlib.util.find_spec("mujoco_warp") is None:
        raise SpecError(bfield, "warp needs the warp extra: pip install -e .[warp]")
    if device == "cuda" and not _cuda_visible():
        raise SpecError(dfield, "cuda needs a CUDA GPU; none is visible (allowed here: cpu)")


def _cuda_visible() -> bool:
    import torch  # only when a run asks for cuda: a sweep's driver checking cpu runs never loads torch

    return torch.cuda.is_available()


def torch_device(device: str = "cpu") -> str:
    """The torch device string of a train.device."""
    return "cuda:0" if device == "cuda" else "cpu"


def make_env(
    task: TaskSpec,
    num_envs: int,
    seed: int,
    nthread: int | None = None,
    lowlevel_policy: Go2Policy | None = None,
    backend: str = "mujoco",
    device: str = "cpu",
):
    """A PushEnv (backend mujoco; device cpu only) or a WarpPushEnv (backend warp; cpu or cuda).

    The C backend's `nthread` means nothing to warp (one batched Data); `lowlevel_policy` walks the
    Go2 on either backend."""
    check_available(backend, device)
    if backend == "mujoco":
        from caiman.sim.env import PushEnv

        return PushEnv(task, num_envs, seed=seed, nthread=nthread, lowlevel_policy=lowlevel_policy)
    from caiman.sim.warp.env import WarpPushEnv

    # graph=True: one captured graph per HL step on the CPU device too (the CUDA default): ~45x faster
    # than eager at 8 worlds on the 2-core CPU (2.7 vs 120 ms per HL step), and bit-identical to it
    # (tests/test_warp_parity.py)
    return WarpPushEnv(
        task, num_envs, seed=seed, device=torch_device(device), graph=True, lowlevel_policy=lowlevel_policy
    )
