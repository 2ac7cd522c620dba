"""The low level a task names (TaskSpec.robot), built on the task's compiled model."""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco

from caiman.errors import SpecError
from caiman.sim.lowlevel.base import LowLevel
from caiman.sim.lowlevel.planar import PlanarLowLevel
from caiman.spec import TaskSpec

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy


def make_lowlevel(task: TaskSpec, model: mujoco.MjModel, policy: Go2Policy | None = None) -> LowLevel:
    """The low level a task asks for. The Go2 walks under `policy`, resolved and loaded by the caller
    (caiman.orchestrate.lowlevel_policy); without one, a SpecError names `caiman lowlevel train
    --robot go2` and CAIMAN_LOWLEVEL_POLICY."""
    if task.robot == "planar":
        return PlanarLowLevel(task, model)
    if task.robot == "go2":
        from caiman.sim.lowlevel.go2 import Go2LowLevel
        from caiman.sim.lowlevel.go2_policy import TRAIN_HINT

        if policy is None:
            raise SpecError(
                "robot go2",
                "no low-level policy given (CAIMAN_LOWLEVEL_POLICY or the `lowlevel-go2` registered "
                f"model, resolved by caiman.orchestrate.lowlevel_policy); {TRAIN_HINT}",
            )
        return Go2LowLevel(task, model, policy.module, policy.spec, policy.source)
    raise NotImplementedError(f"low level {task.robot!r} is not implemented yet")
