"""Low levels: what turns a high-level base-velocity command into one HL step of physics.

The env owns the batch, the object and the episode logic; a low level owns the robot's degrees of
freedom: it writes the robot's initial pose, reads its pose and velocity, and advances the physics
by one HL step given (vx, vy, wz) commands in the robot frame. The planar low level is a MuJoCo
actuator (velocity servos on a site of the base), so one HL step is one C call with no Python per
physics step. The legged low level (caiman.sim.lowlevel.go2.Go2LowLevel) plugs in behind the same
interface and runs its policy at 1 / ll_dt between batch calls.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import batch as mjbatch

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
