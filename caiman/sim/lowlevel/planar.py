"""The planar low level: the base's velocity servos (caiman.sim.robots.planar) track the command.

One HL step is one `mujoco.batch` call: the servos are MuJoCo actuators, so there is no Python per
physics step.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from caiman.sim.lowlevel.base import Advance, LowLevel
from caiman.sim.robots.planar import COMMAND_ACTUATORS
from caiman.sim.robots.planar import JOINTS as ROBOT_JOINTS
from caiman.spec import TaskSpec


class PlanarLowLevel(LowLevel):
    """Velocity servos on a planar base: the command is the actuators' ctrl, one batch call per HL step.

    The physics is recorded with `Batch.rollout`, which is `step` plus a copy of sensordata after
    every substep: the env gets the contact sensors at every physics step for the cost of a memcpy.
    """

    name = "planar"

    def __init__(self, task: TaskSpec, model: mujoco.MjModel):
        super().__init__(task, model)
        self.nstep = round(task.hl_dt / task.physics_dt)
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in ROBOT_JOINTS])
        self._vadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in ROBOT_JOINTS])
        self._uadr = np.array([model.actuator(a).id for a in COMMAND_ACTUATORS])
        if not all((np.diff(a) == 1).all() for a in (self._qadr, self._vadr, self._uadr)):
            raise ValueError("the planar robot's joints and actuators must be contiguous")
        self._q = slice(int(self._qadr[0]), int(self._qadr[0]) + 3)
        self._dq = slice(int(self._vadr[0]), int(self._vadr[0]) + 3)
        self._u = slice(int(self._uadr[0]), int(self._uadr[0]) + 3)
        self._out: dict | None = None

    def attach(self, batch: mjbatch.Batch) -> None:
        super().attach(batch)
        self._qpos = batch.bind("qpos")
        self._qvel = batch.bind("qvel")
        self._ctrl = batch.bind("ctrl")
        ns = self.model.nsensordata
        self._out = {"sensordata": np.empty((batch.nsim, self.nstep, ns), np.float64)}
        self._lin = np.zeros((batch.nsim, 3))
        self._ang = np.zeros((batch.nsim, 3))

    def set_pose(self, ids: np.ndarray, pose: np.ndarray) -> None:
        self._qpos[ids, self._q] = pose
        self._qvel[ids, self._dq] = 0.0
        self._ctrl[ids, self._u] = 0.0

    def pose(self) -> np.ndarray:
        return self._qpos[:, self._q]

    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        # the planar base has no vz, wx, wy: those columns stay 0
        self._lin[:, :2] = self._qvel[:, self._dq][:, :2]
        self._ang[:, 2] = self._qvel[:, self._dq.start + 2]
        return self._lin, self._ang

    def joint_state(self) -> np.ndarray:
        out = np.concatenate([self._qpos[:, self._q], self._qvel[:, self._dq]], axis=1)
        out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi  # yaw, wrapped as in the observations
        return out

    def advance(self, commands: np.ndarray) -> Advance:
        assert self.batch is not None and self._out is not None, "attach() first"
        self._ctrl[:, self._u] = commands
        failed = np.zeros(self.batch.nsim, bool)
        try:
            out = self.batch.rollout(self.nstep, record=("sensordata",), out=self._out)
        except mjbatch.SimulationError as err:
            failed[err.ids] = True
            out = self._out
        return Advance(samples=out["sensordata"], failed=failed)
