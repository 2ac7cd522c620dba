"""The robots of WarpPushEnv: what one HL step does below the HL command, on the env's torch device.

The same two low levels as the C backend's caiman.sim.lowlevel, on torch views of the warp arrays:
- WarpPlanar: the command drives the base's velocity servos for the HL step's physics steps (one
  captured graph per HL step);
- WarpGo2: each of the HL step's LL steps builds the LL policy's observation of every world on the
  device, runs the TorchScript policy there, sets the PD targets and runs the LL step's physics
  substeps (one captured graph per LL step, replayed ll_per_hl times); a fall (the LL spec's
  termination, tested after every LL step) is reported like the C backend's Advance.fell.

The Go2's observation, joint targets and fall test are the functions of caiman.sim.go2_velocity_terms
that the C backend and the LL trainer use (they take torch tensors too; tested equal to the numpy
results), so a policy runs on warp on the inputs it was trained on.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from caiman.sim import go2_velocity_terms as llterms
from caiman.sim.lowlevel.go2 import go2_layout
from caiman.sim.robots.planar import COMMAND_ACTUATORS
from caiman.sim.robots.planar import JOINTS as PLANAR_JOINTS
from caiman.sim.warp.runtime import wp

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

# the WarpPushEnv a low level drives (its torch views, buffers and _run_physics): not imported, since
# the env module imports this one
WarpEnv = Any


def _contiguous(ids: list[int], what: str) -> slice:
    if ids != list(range(ids[0], ids[0] + len(ids))):
        raise ValueError(f"{what} must be contiguous")
    return slice(ids[0], ids[0] + len(ids))


class WarpPlanar:
    """The planar base: (vx, vy, wz) velocity servos on slide-x, slide-y and hinge-yaw joints."""

    name = "planar"
    source = ""
    joint_width = 6  # qpos and qvel of the three joints

    def __init__(self, env: WarpEnv) -> None:
        m = env.model
        self.env = env
        self._q = _contiguous([int(m.jnt_qposadr[m.joint(j).id]) for j in PLANAR_JOINTS], "planar joints")
        self._dq = _contiguous([int(m.jnt_dofadr[m.joint(j).id]) for j in PLANAR_JOINTS], "planar joints")
        self._u = _contiguous([m.actuator(a).id for a in COMMAND_ACTUATORS], "planar actuators")

    def advance(self, cmd: torch.Tensor) -> torch.Tensor | None:
        """Run the HL step under commands cmd (N, 3) float64; the planar base cannot fall: None."""
        self.env._ctrl[:, self._u] = cmd.float()
        self.env._run_physics("hl", self.env.nstep, self.env._samples_wp)
        return None

    def pose(self) -> torch.Tensor:
        return self.env._qpos[:, self._q].double()

    def velocity(self) -> tuple[torch.Tensor, torch.Tensor]:
        """World linear and angular velocities (N, 3) float64; no vz, wx, wy on the planar base."""
        v = self.env._qvel[:, self._dq].double()
        zero = torch.zeros_like(v[:, :1])
        return torch.cat([v[:, :2], zero], dim=1), torch.cat([zero, zero, v[:, 2:3]], dim=1)

    def joint_state(self, pose: torch.Tensor) -> torch.Tensor:
        """The robot's rows of the "full" observation: its pose (yaw wrapped, as `pose`) and velocity."""
        return torch.cat([pose, self.env._qvel[:, self._dq].double()], dim=1)

    def set_pose(self, ids: torch.Tensor, pose: np.ndarray) -> None:
        e = self.env
        e._qpos[ids, self._q] = e._f32(pose)
        e._qvel[ids, self._dq] = 0.0
        e._ctrl[ids, self._u] = 0.0

    def reset(self, ids: torch.Tensor) -> None:
        """Nothing beyond set_pose."""

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        """No memory of its own."""


class WarpGo2:
    """The Go2 under its TorchScript LL policy ((N, 48) -> (N, 12)), as caiman.sim.lowlevel.go2."""

    name = "go2"
    joint_width = 37  # qpos 19 (base position, quaternion wxyz, 12 joint angles) and qvel 18

    def __init__(self, env: WarpEnv, policy: Go2Policy) -> None:
        m, task, spec = env.model, env.task, policy.spec
        self.env, self.spec, self.source = env, spec, policy.source
        # on another device a copy: .to() moves a module in place, and the caller's C-backend
        # evaluations (GIFs) share the one Go2Policy
        self.policy = (
            policy.module if env.device.type == "cpu" else copy.deepcopy(policy.module).to(env.device)
        )
        lay = go2_layout(task, m, spec)
        self.nsub, self.nll = lay.nsub, lay.nll
        self._q, self._dq, self._u, self._trunk_col = lay.q, lay.dq, lay.u, lay.trunk_col
        dev = env.device
        self.nominal = torch.as_tensor(lay.nominal, device=dev)
        self.stand_joints = torch.as_tensor(lay.stand_joints, device=dev)
        self._stand = torch.as_tensor(lay.stand, device=dev)
        self.action = torch.zeros(env.num_envs, 12, dtype=torch.float64, device=dev)
        # one LL step's sensordata (its graph writes here; copied into the HL step's samples)
        with wp.ScopedDevice(env._wpdev):
            self._stage_wp = wp.zeros((self.nsub, env.num_envs, m.nsensordata), dtype=float)
        self._stage = wp.to_torch(self._stage_wp)

    def _rot(self) -> torch.Tensor:
        return llterms.quat_to_matrix(self.env._qpos[:, self._q.start + 3 : self._q.start + 7].double())

    def advance(self, cmd: torch.Tensor) -> torch.Tensor:
        """The HL step's LL steps under commands cmd (N, 3) float64; returns which robots fell."""
        e, c = self.env, self.spec.control
        fell = torch.zeros(e.num_envs, dtype=torch.bool, device=e.device)
        rot = self._rot()
        for k in range(self.nll):
            obs = llterms.policy_observation(
                e._qpos[:, self._q].double(),
                e._qvel[:, self._dq].double(),
                cmd,
                self.action,
                self.stand_joints,
                rot,
            )
            with torch.inference_mode():
                out = self.policy(obs.float())
            a, _ = llterms.zero_nonfinite(out.double().reshape(e.num_envs, 12))
            a, targets = llterms.joint_targets(a, self.nominal, c)
            e._ctrl[:, self._u] = targets.float()
            e._run_physics("ll", self.nsub, self._stage_wp)
            e._samples[k * self.nsub : (k + 1) * self.nsub] = self._stage
            self.action.copy_(a)  # in place: `a` may be an inference tensor (the trainer's rollout)
            rot = self._rot()
            trunk = (self._stage[:, :, self._trunk_col] > 0).any(dim=0)
            fell |= llterms.falls(self.spec.termination, rot, e._qpos[:, self._q.start + 2].double(), trunk)
        return fell

    def pose(self) -> torch.Tensor:
        q = self.env._qpos[:, self._q].double()
        w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
        # as the C backend: w^2 + x^2 - y^2 - z^2 rather than 1 - 2(y^2 + z^2), since |q| may drift
        yaw = torch.atan2(2 * (w * z + x * y), w * w + x * x - y * y - z * z)
        return torch.stack([q[:, 0], q[:, 1], yaw], dim=1)

    def velocity(self) -> tuple[torch.Tensor, torch.Tensor]:
        """World linear and angular velocities (N, 3) float64 (the free joint's angular velocity is
        in the base frame)."""
        v = self.env._qvel[:, self._dq].double()
        return v[:, 0:3], torch.einsum("nij,nj->ni", self._rot(), v[:, 3:6])

    def joint_state(self, pose: torch.Tensor) -> torch.Tensor:
        e = self.env
        return torch.cat([e._qpos[:, self._q].double(), e._qvel[:, self._dq].double()], dim=1)

    def set_pose(self, ids: torch.Tensor, pose: np.ndarray) -> None:
        """Standing at rest at (x, y, yaw) as the LL env resets (its "stand" keyframe), PD targets at
        nominal, no previous action."""
        e = self.env
        pose = torch.as_tensor(
            np.array(pose, np.float64), device=e.device
        )  # a copy: pose may be a broadcast view
        q = self._stand.expand(len(ids), 19).clone()
        q[:, 0:2] = pose[:, 0:2]
        q[:, 3] = torch.cos(pose[:, 2] / 2)
        q[:, 4:6] = 0.0
        q[:, 6] = torch.sin(pose[:, 2] / 2)
        e._qpos[ids, self._q] = q.float()
        e._qvel[ids, self._dq] = 0.0
        e._ctrl[ids, self._u] = self.nominal.float()
        self.action[ids] = 0.0

    def reset(self, ids: torch.Tensor) -> None:
        """Done by set_pose (legs to the standing angles at rest, targets nominal, no previous action)."""

    def state_dict(self) -> dict:
        return {"action": self.action.cpu().clone()}

    def load_state_dict(self, state: dict) -> None:
        self.action[:] = state["action"].to(self.env.device)
