"""Low levels: what turns a high-level base-velocity command into one HL step of physics.

The env owns the batch, the object and the episode logic; a low level owns the robot's degrees of
freedom: it writes the robot's initial pose, reads its pose and velocity, and advances the physics
by one HL step given (vx, vy, wz) commands in the robot frame. The planar low level is a MuJoCo
actuator (velocity servos on a site of the base), so one HL step is one C call with no Python per
physics step. The legged low level (caiman.sim.go2_lowlevel.Go2LowLevel) plugs in behind the same
interface and runs its policy at 1 / ll_dt between batch calls.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from caiman.sim.scene import COMMAND_ACTUATORS, ROBOT_JOINTS
from caiman.spec import TaskSpec


@dataclass
class Advance:
    """The result of one HL step of physics."""

    samples: np.ndarray  # (nsim, nsample, nsensordata) sensordata sampled during the step
    failed: np.ndarray  # (nsim,) bool: MuJoCo raised in these simulations (state kept from before)
    fell: np.ndarray | None = None  # (nsim,) bool: the robot fell (a legged low level); None: cannot fall


class LowLevel(ABC):
    """The interface between the env and a low-level controller."""

    name: str = ""
    source: str = ""  # where a learnt controller's policy came from ("" for none)

    def __init__(self, task: TaskSpec, model: mujoco.MjModel):
        self.task = task
        self.model = model
        self.batch: mjbatch.Batch | None = None

    def attach(self, batch: mjbatch.Batch) -> None:
        """Bind the batch's fields this low level reads and writes; called once by the env."""
        self.batch = batch

    @abstractmethod
    def set_pose(self, ids: np.ndarray, pose: np.ndarray) -> None:
        """Place the robots of simulations ids at world poses (x, y, yaw), (len(ids), 3), at rest."""

    @abstractmethod
    def pose(self) -> np.ndarray:
        """Robot world poses (x, y, yaw) of all simulations, (nsim, 3); yaw not wrapped."""

    @abstractmethod
    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Robot linear and angular velocities in the world frame, (nsim, 3) each, valid until the next call."""

    @abstractmethod
    def joint_state(self) -> np.ndarray:
        """The robot's own qpos and qvel, (nsim, k), for the full state (angles wrapped to [-pi, pi))."""

    @abstractmethod
    def advance(self, commands: np.ndarray) -> Advance:
        """Run one HL step of physics in every simulation under commands (nsim, 3) in the robot frame."""

    def reset(self, ids: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Clear the low level's own memory (action history, ...) of simulations ids."""

    def state_dict(self) -> dict:
        """The low level's own memory that the physics rows do not hold ({} if none), for checkpoints."""
        return {}

    def load_state_dict(self, state: dict) -> None:  # noqa: B027 - optional hook
        """Restore a state_dict of a low level of the same task and batch size."""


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
