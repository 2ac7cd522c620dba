"""The Go2 low level: a trained velocity-tracking policy walks the Go2 in the HL scene.

One HL step (task.hl_dt, 0.2 s) is task.ll_per_hl LL steps (task.ll_dt, 0.02 s, the LL's control_dt).
Each LL step builds the LL policy observation of every simulation with the LL env's own
functions (caiman.sim.go2_velocity: policy_observation: base-frame velocities, projected gravity, the HL command as the
velocity command, joint angles and velocities, the previous action; clean, as the LL's evaluation
sees it), runs one batched TorchScript inference (CPU, inference mode), turns the actions into PD
targets (joint_targets: nominal + action_scale * clipped action) and runs the LL step's physics
substeps (4 at 200 Hz) in one `Batch.rollout` call that records sensordata after every substep. The
Advance carries all ll_per_hl * substeps samples, so the env's robot-object contact flag sees every
physics step, as with the planar low level.

A Go2 that falls (the LL spec's termination: trunk on the ground, tilt or base height, tested after
every LL step as the LL env does) is reported in Advance.fell; the env treats it as unstable and
resets it.

The policy and its LowLevelSpec are given, already loaded (caiman.sim.lowlevel.go2_policy.Go2Policy): the
caller resolves them (caiman.orchestrate.lowlevel_policy: CAIMAN_LOWLEVEL_POLICY, the registry, or the
copy a training run pinned).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch

from caiman.errors import SpecError
from caiman.sim import go2_velocity_terms as llterms
from caiman.sim.lowlevel.base import Advance, LowLevel
from caiman.sim.robots import go2
from caiman.spec import TaskSpec
from caiman.spec.lowlevel import LowLevelSpec

ROOT_JOINT = "robot_root"


@dataclass(frozen=True)
class Go2Layout:
    """Where the Go2 sits in an HL scene's model, and the LL spec's poses: one check for both backends."""

    q: slice  # qpos: base position, quaternion wxyz, 12 joint angles (19)
    dq: slice  # qvel: base linear and angular velocity, 12 joint velocities (18)
    u: slice  # the 12 position servos
    trunk_col: int  # the trunk-contact sensor's column in sensordata
    nsub: int  # physics substeps per LL step
    nll: int  # LL steps per HL step
    nominal: np.ndarray  # (12,) PD targets at zero action
    stand_joints: np.ndarray  # (12,) the standing joint angles (an LL observation's reference)
    stand: np.ndarray  # the LL env's "stand" keyframe qpos (MJCF precision): base height and joints


def go2_layout(task: TaskSpec, model: mujoco.MjModel, spec: LowLevelSpec) -> Go2Layout:
    """The Go2's layout in `model`, checked against the LL spec it was trained under: its control_dt
    is the task's ll_dt, its physics_dt the scene's timestep, its servos' gains the spec's, and its
    joints and actuators contiguous (so both backends address them as slices)."""
    t, c = spec.timing, spec.control
    dt = float(model.opt.timestep)
    if abs(task.ll_dt - t.control_dt) > 1e-9:
        raise SpecError(
            f"task {task.name}",
            f"the Go2 low level steps every {t.control_dt} s (its control_dt), got {task.ll_dt}",
            "ll_dt",
        )
    if abs(dt - t.physics_dt) > 1e-12:
        raise ValueError(f"the scene's timestep {dt} is not the low level's physics_dt {t.physics_dt}")
    jid = model.joint(ROOT_JOINT).id
    q0, v0 = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
    qadr = [int(model.jnt_qposadr[model.joint(j).id]) for j in go2.JOINT_NAMES]
    vadr = [int(model.jnt_dofadr[model.joint(j).id]) for j in go2.JOINT_NAMES]
    uadr = [model.actuator(a).id for a in go2.ACTUATOR_NAMES]
    if qadr != list(range(q0 + 7, q0 + 19)) or vadr != list(range(v0 + 6, v0 + 18)):
        raise ValueError("the Go2's free joint and leg joints must be contiguous in qpos and qvel")
    if uadr != list(range(uadr[0], uadr[0] + 12)):
        raise ValueError("the Go2's actuators must be contiguous")
    u = slice(uadr[0], uadr[0] + 12)
    kp, kd = model.actuator_gainprm[u, 0], -model.actuator_biasprm[u, 2]
    if not (np.allclose(kp, c.kp) and np.allclose(kd, c.kd)):
        raise ValueError(
            f"the scene's Go2 servos (kp {kp[0]:g}, kd {kd[0]:g}) are not the low level's "
            f"(kp {c.kp:g}, kd {c.kd:g})"
        )
    standalone = llterms.lowlevel_model(spec)
    return Go2Layout(
        q=slice(q0, q0 + 19),
        dq=slice(v0, v0 + 18),
        u=u,
        trunk_col=int(model.sensor_adr[model.sensor(go2.TRUNK_SENSOR).id]),
        nsub=t.substeps,
        nll=task.ll_per_hl,
        nominal=llterms.nominal_targets(c, standalone),
        stand_joints=go2.standing_joints(),
        stand=standalone.key_qpos[standalone.key("stand").id].copy(),
    )


class Go2LowLevel(LowLevel):
    """The Go2 under a TorchScript LL policy ((N, 48) observations -> (N, 12) actions)."""

    name = "go2"

    def __init__(
        self,
        task: TaskSpec,
        model: mujoco.MjModel,
        policy: torch.jit.ScriptModule,
        spec: LowLevelSpec,
        source: str = "",
    ):
        super().__init__(task, model)
        self.policy = policy
        self.spec = spec
        self.source = source
        lay = go2_layout(task, model, spec)
        self.nsub, self.nll = lay.nsub, lay.nll
        self._q, self._dq, self._u, self._trunk_col = lay.q, lay.dq, lay.u, lay.trunk_col
        self.stand_joints, self.nominal, self._stand = lay.stand_joints, lay.nominal, lay.stand
        self.action = np.zeros((0, 12))

    def attach(self, batch: mjbatch.Batch) -> None:
        super().attach(batch)
        n, ns = batch.nsim, self.model.nsensordata
        self._qpos = batch.bind("qpos")
        self._qvel = batch.bind("qvel")
        self._ctrl = batch.bind("ctrl")
        self._sub = {"sensordata": np.empty((n, self.nsub, ns), np.float64)}
        self._samples = np.empty((n, self.nll * self.nsub, ns), np.float64)
        self.action = np.zeros((n, 12))  # the previous clipped action, an LL observation
        self._lin = np.zeros((n, 3))
        self._ang = np.zeros((n, 3))

    # ------------------------------------------------------------------ state

    def _rot(self) -> np.ndarray:
        return llterms.quat_to_matrix(self._qpos[:, self._q.start + 3 : self._q.start + 7])

    def set_pose(self, ids: np.ndarray, pose: np.ndarray) -> None:
        """Standing at rest at (x, y, yaw) as the LL env resets (its "stand" keyframe: the standing angles,
        feet on the ground), PD targets at nominal, no previous action."""
        pose = np.asarray(pose, np.float64)
        q = np.zeros((len(ids), 19))
        q[:, 0:2] = pose[:, 0:2]
        q[:, 2] = self._stand[2]
        q[:, 3] = np.cos(pose[:, 2] / 2)
        q[:, 6] = np.sin(pose[:, 2] / 2)
        q[:, 7:] = self._stand[7:]
        self._qpos[ids, self._q] = q
        self._qvel[ids, self._dq] = 0.0
        self._ctrl[ids, self._u] = self.nominal
        self.action[ids] = 0.0

    def reset(self, ids: np.ndarray) -> None:
        """Legs to the standing angles at rest, PD targets to nominal, previous action to zero."""
        q0, v0 = self._q.start, self._dq.start
        self._qpos[ids, q0 + 7 : q0 + 19] = self._stand[7:]
        self._qvel[ids, v0 + 6 : v0 + 18] = 0.0
        self._ctrl[ids, self._u] = self.nominal
        self.action[ids] = 0.0

    def pose(self) -> np.ndarray:
        q = self._qpos[:, self._q]
        w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
        # yaw of the base's heading; w^2 + x^2 - y^2 - z^2 rather than 1 - 2(y^2 + z^2): |q| may drift
        yaw = np.arctan2(2 * (w * z + x * y), w * w + x * x - y * y - z * z)
        return np.stack([q[:, 0], q[:, 1], yaw], axis=1)

    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        # the free joint's linear velocity is in the world frame, its angular velocity in the base frame
        self._lin[:] = self._qvel[:, self._dq.start : self._dq.start + 3]
        self._ang[:] = np.einsum(
            "nij,nj->ni", self._rot(), self._qvel[:, self._dq.start + 3 : self._dq.start + 6]
        )
        return self._lin, self._ang

    def joint_state(self) -> np.ndarray:
        """qpos (19: base position, quaternion wxyz, 12 joint angles) and qvel (18), (nsim, 37)."""
        return np.concatenate([self._qpos[:, self._q], self._qvel[:, self._dq]], axis=1)

    def state_dict(self) -> dict:
        return {"action": self.action.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.action[:] = state["action"]

    # ------------------------------------------------------------------ one HL step

    def act(self, commands: np.ndarray, rot: np.ndarray | None = None) -> np.ndarray:
        """The policy's actions (nsim, 12) for the current states under commands (nsim, 3), rows with a
        NaN or inf zeroed (joint_targets clips them)."""
        obs = llterms.policy_observation(
            self._qpos[:, self._q], self._qvel[:, self._dq], commands, self.action, self.stand_joints, rot
        )
        with torch.inference_mode():
            out = self.policy(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)))
        a, _ = llterms.zero_nonfinite(out.to(torch.float64).numpy().reshape(len(obs), 12))
        return a

    def advance(self, commands: np.ndarray) -> Advance:
        assert self.batch is not None, "attach() first"
        n, nsub = self.batch.nsim, self.nsub
        failed = np.zeros(n, bool)
        fell = np.zeros(n, bool)
        rot = self._rot()
        for k in range(self.nll):
            a, targets = llterms.joint_targets(self.act(commands, rot), self.nominal, self.spec.control)
            self._ctrl[:, self._u] = targets
            try:
                out = self.batch.rollout(nsub, record=("sensordata",), out=self._sub)
            except mjbatch.SimulationError as err:
                failed[err.ids] = True
                out = self._sub
            sub = out["sensordata"]
            self._samples[:, k * nsub : (k + 1) * nsub] = sub
            self.action[:] = a
            rot = self._rot()
            trunk = (sub[:, :, self._trunk_col] > 0).any(axis=1)
            fell |= llterms.falls(self.spec.termination, rot, self._qpos[:, self._q.start + 2], trunk)
        return Advance(samples=self._samples, failed=failed, fell=fell & ~failed)
