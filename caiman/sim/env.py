"""PushEnv: N pushing simulations on one `mujoco.batch.Batch`, as an rsl-rl VecEnv.

One HL step is one C call into the batch (the planar low level is a MuJoCo actuator); everything
around it (observations, success, resets, domain randomisation) is vectorised numpy on the batch's
bound arrays, with no Python per env or per physics step.

Observation groups (float32, (N, d), world frame):
- "policy", "critic": Table I: robot lin vel 3, ang vel 3, robot pose (x, y, yaw) 3, object pose 3,
  target 2, previous (clipped) command 3, then (x, y, yaw) per wall;
- "state": s_h, 12: robot pose 3, object pose 3, robot (vx, vy, wz) 3, object (vx, vy, wz) 3;
- "object": object position (x, y);
- "full": robot qpos and qvel, object pose and velocity, target, walls.
Yaws are wrapped to [-pi, pi); the planar base's vz, wx and wy are 0. With robot go2 (the
Go2LowLevel: an LL policy at 50 Hz under the HL command) every group has the planar layout but
"full", whose robot part is the Go2's qpos (19) and qvel (18); a Go2 that falls is reset as unstable.

step() returns (obs, rewards, dones, extras): rewards is the sparse success indicator
1[|p_o - p_t| < eps_s]; dones (long) marks envs whose episode ended at this step (timeout or
instability), which are reset inside step, so obs are post-reset. extras describe this step before
any reset: time_outs, success, achieved_velocity (robot vx, vy, wz, world frame, end of step),
next_state (s_h at the end of the step), contact (robot-object contact at any physics step of the
HL step, from a MuJoCo contact sensor sampled every substep), final_distance, out_of_bounds (the
object left the task's arena: a terminal, not a timeout), unstable (envs reset
because MuJoCo auto-reset them, raised, or produced NaN / runaway states; their next_state rows are
a finite stand-in and must be filtered out) and log (scalar floats for rsl-rl's logger).
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from caiman.sim import scene
from caiman.sim.layout import POLICY, STATE
from caiman.sim.lowlevel.factory import make_lowlevel
from caiman.sim.spawn import sample_initial
from caiman.spec import TaskSpec

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy

MAX_SPEED = 100.0  # m/s or rad/s: any qvel faster than this is an instability
MAX_DISTANCE = 1e3  # any |qpos| beyond this (m, rad) is an instability


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


class PushEnv(VecEnv):
    """Batched pushing task: HL commands (vx, vy, wz) in the robot frame every hl_dt seconds."""

    def __init__(
        self,
        task: TaskSpec,
        num_envs: int,
        seed: int,
        nthread: int | None = None,
        device="cpu",
        lowlevel_policy: Go2Policy | None = None,
    ):
        self.task = task
        self.num_envs = int(num_envs)
        self.num_actions = 3
        self.max_episode_length = task.episode_steps
        self.device = torch.device(device)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.model = scene.build_model(task)
        nthread = (os.cpu_count() or 1) if nthread is None else nthread
        self.batch = mjbatch.Batch(self.model, self.num_envs, min(nthread, self.num_envs))
        self.lowlevel = make_lowlevel(task, self.model, lowlevel_policy)
        self.lowlevel.attach(self.batch)
        self.cfg = {
            "task": task.model_dump(mode="json"),
            "num_envs": self.num_envs,
            "seed": seed,
            "nthread": self.batch.nthread,
            "lowlevel": self.lowlevel.name,
        }
        if self.lowlevel.source:
            self.cfg["lowlevel_policy"] = self.lowlevel.source

        m = self.model
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._time = self.batch.bind("time")
        self._mocap = self.batch.bind("mocap_pos")
        oq = int(m.jnt_qposadr[m.joint(scene.OBJECT_JOINTS[0]).id])
        ov = int(m.jnt_dofadr[m.joint(scene.OBJECT_JOINTS[0]).id])
        self._oq, self._ov = slice(oq, oq + 3), slice(ov, ov + 3)
        self._obody = m.body("object").id
        self._contact_col = int(m.sensor_adr[m.sensor(scene.SENSOR_ROBOT_OBJECT).id])
        self._limits = np.array([task.command_limits.vx, task.command_limits.vy, task.command_limits.wz])
        self._walls = np.array([[w.x, w.y, wrap_angle(np.float64(w.yaw))] for w in task.walls]).reshape(-1)
        self._setup_randomization()

        self.target = np.zeros((self.num_envs, 2))
        self.prev_action = np.zeros((self.num_envs, 3))
        self.physics_s = 0.0  # wall time spent inside the low level's physics (benchmarks read it)
        self.object_mass = np.full(self.num_envs, task.object.mass)
        self.object_friction = np.full(self.num_envs, task.object.friction)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.unstable_resets = 0  # total over the env's life
        # sensordata sampled during the last step, (N, nsample, nsensordata): a view the next step overwrites
        self.last_samples: np.ndarray | None = None
        self._obs: TensorDict | None = None
        self.reset()

    # ------------------------------------------------------------------ sizes

    @property
    def obs_dims(self) -> dict[str, int]:
        """Width of each observation group."""
        nw = 3 * len(self.task.walls)
        full = self.lowlevel.joint_state().shape[1] + 6 + 2 + nw
        return {
            "policy": POLICY.width(len(self.task.walls)),
            "critic": POLICY.width(len(self.task.walls)),
            "state": STATE.width,
            "object": 2,
            "full": full,
        }

    # ------------------------------------------------------------------ VecEnv

    def reset(self) -> TensorDict:
        """Reset every env; returns the observations."""
        self._reset_ids(np.arange(self.num_envs))
        self._obs = self._observations()
        return self._obs

    def get_observations(self) -> TensorDict:
        assert self._obs is not None
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One HL step: clip the commands, run the low level, score, reset finished envs."""
        cmd = actions.detach().to("cpu", torch.float64).numpy().reshape(self.num_envs, 3)
        finite = np.isfinite(cmd).all(axis=1)
        if not finite.all():
            cmd = np.where(finite[:, None], cmd, 0.0)  # an env with a NaN command stands still
        cmd = np.clip(cmd, -self._limits, self._limits)

        t0 = self._time.copy()
        tp = time.perf_counter()
        adv = self.lowlevel.advance(cmd)
        self.physics_s += time.perf_counter() - tp
        self.last_samples = adv.samples
        unstable = adv.failed | self._unstable(t0)
        if adv.fell is not None:  # a fallen legged robot is reset like an unstable simulation
            unstable |= adv.fell
        contact = (adv.samples[:, :, self._contact_col] > 0).any(axis=1) & ~adv.failed

        s, _, _ = self._state()
        dist = np.hypot(s[:, 3] - self.target[:, 0], s[:, 4] - self.target[:, 1])
        success = (dist < self.task.success_threshold) & ~unstable
        if unstable.any():
            # a finite stand-in: consumers filter these rows by extras["unstable"]
            s[unstable] = self._last_state[unstable]
            dist[unstable] = np.linalg.norm(s[unstable, STATE.object_xy] - self.target[unstable], axis=1)

        out = self._out_of_bounds(s) & ~unstable
        self.prev_action = cmd
        self.episode_length_buf += 1
        timeouts = (self.episode_length_buf >= self.max_episode_length).cpu().numpy() & ~unstable & ~out
        dones = timeouts | unstable | out
        done_ids = np.flatnonzero(dones)
        if done_ids.size:
            self._reset_ids(done_ids)
            self._obs = self._observations()
        else:
            self._obs = self._observations(s)
        self.unstable_resets += int(unstable.sum())

        log = {
            "env/unstable_resets": float(unstable.sum()),
            "env/contact_rate": float(contact.mean()),
        }
        if self.task.arena is not None:
            log["env/out_of_bounds"] = float(out.sum())
        if adv.fell is not None:
            log["env/falls"] = float(adv.fell.sum())
        if not finite.all():
            log["env/nonfinite_actions"] = float((~finite).sum())
        if timeouts.any():
            log["env/episode_success"] = float(success[timeouts].mean())
            log["env/final_distance"] = float(dist[timeouts].mean())
        dev = self.device
        next_state = torch.from_numpy(s.astype(np.float32)).to(dev)
        extras = {
            "time_outs": torch.from_numpy(timeouts).to(dev),
            "success": torch.from_numpy(success).to(dev),
            "achieved_velocity": next_state[:, STATE.robot_velocity].clone(),
            "next_state": next_state,
            "contact": torch.from_numpy(contact).to(dev),
            "final_distance": torch.from_numpy(dist.astype(np.float32)).to(dev),
            "unstable": torch.from_numpy(unstable).to(dev),
            "out_of_bounds": torch.from_numpy(out).to(dev),
            "log": log,
        }
        rewards = torch.from_numpy(success.astype(np.float32)).to(dev)
        return self._obs, rewards, torch.from_numpy(dones.astype(np.int64)).to(dev), extras

    def _out_of_bounds(self, s: np.ndarray) -> np.ndarray:
        """Envs whose object centre (in state rows `s`) has left the task's arena (none without one)."""
        arena = self.task.arena
        if arena is None:
            return np.zeros(self.num_envs, bool)
        x, y = s[:, 3], s[:, 4]
        inside = (x >= arena.x[0]) & (x <= arena.x[1]) & (y >= arena.y[0]) & (y <= arena.y[1])
        return ~inside

    def sensor_columns(self, name: str) -> slice:
        """Columns of a named sensor in `last_samples` (sensordata sampled during the last step)."""
        sid = self.model.sensor(name).id
        adr = int(self.model.sensor_adr[sid])
        return slice(adr, adr + int(self.model.sensor_dim[sid]))

    def place(
        self,
        ids: np.ndarray,
        robot: np.ndarray | None = None,
        obj: np.ndarray | None = None,
        target: np.ndarray | None = None,
    ) -> TensorDict:
        """Put envs ids at rest at given poses (x, y, yaw) and target (x, y); for scripted runs and tests."""
        ids = np.asarray(ids, dtype=np.int64)
        if robot is not None:
            self.lowlevel.set_pose(ids, np.broadcast_to(robot, (len(ids), 3)))
        if obj is not None:
            self._qpos[ids, self._oq] = obj
            self._qvel[ids, self._ov] = 0.0
        if target is not None:
            self.target[ids] = target
            self._mocap[ids, 0, :2] = self.target[ids]
        self._obs = self._observations()
        return self._obs

    # ------------------------------------------------------------------ state

    def object_pose(self) -> np.ndarray:
        """Object world poses (x, y, yaw), yaw wrapped, (N, 3)."""
        p = self._qpos[:, self._oq].copy()
        p[:, 2] = wrap_angle(p[:, 2])
        return p

    def _state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s_h (N, 12) float64, and the robot's world linear and angular velocities (N, 3) each."""
        s = np.empty((self.num_envs, STATE.width))
        s[:, STATE.robot_pose] = self.lowlevel.pose()
        s[:, STATE.object_pose] = self._qpos[:, self._oq]
        lin, ang = self.lowlevel.velocity()
        v = STATE.robot_velocity
        s[:, v.start : v.start + 2] = lin[:, :2]  # vx, vy
        s[:, v.stop - 1] = ang[:, 2]  # wz
        s[:, STATE.object_velocity] = self._qvel[:, self._ov]
        yaws = s[
            :, STATE.robot_yaw : STATE.object_yaw + 1 : 3
        ]  # a view of the two yaw columns, wrapped in place
        np.add(yaws, np.pi, out=yaws)
        np.mod(yaws, 2 * np.pi, out=yaws)
        np.subtract(yaws, np.pi, out=yaws)
        return s, lin, ang

    def _observations(self, s: np.ndarray | None = None) -> TensorDict:
        """The observation groups; s is s_h when the caller has it and no env was reset since."""
        if s is None:
            s, lin, ang = self._state()
        else:
            lin, ang = self.lowlevel.velocity()
        self._last_state = s
        n = self.num_envs
        walls = np.broadcast_to(self._walls, (n, self._walls.size))
        # Table I order (caiman.sim.layout.POLICY): the robot and object poses are adjacent in s_h
        policy = np.concatenate(
            [
                lin,
                ang,
                s[:, STATE.robot_pose.start : STATE.object_pose.stop],
                self.target,
                self.prev_action,
                walls,
            ],
            axis=1,
        )
        full = np.concatenate(
            [
                self.lowlevel.joint_state(),
                s[:, STATE.object_pose],
                s[:, STATE.object_velocity],
                self.target,
                walls,
            ],
            axis=1,
        )
        to = self._tensor
        return TensorDict(
            {
                "policy": to(policy),
                "critic": to(policy),
                "state": to(s),
                "object": to(s[:, STATE.object_xy]),
                "full": to(full),
            },
            batch_size=[n],
            device=self.device,
        )

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)

    def _unstable(self, t0: np.ndarray) -> np.ndarray:
        """Simulations that MuJoCo auto-reset (time did not advance by hl_dt) or that blew up (NaN too)."""
        bad = np.abs(self._time - t0 - self.task.hl_dt) > 0.5 * self.model.opt.timestep
        bad |= ~(np.abs(self._qvel) <= MAX_SPEED).all(axis=1)
        bad |= ~(np.abs(self._qpos) <= MAX_DISTANCE).all(axis=1)
        return bad

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict:
        """Everything that determines the next steps: physics rows, per-env parameters, buffers, RNG,
        and the low level's own memory (the Go2's previous LL action) under "lowlevel" if it has any."""
        state = {
            "physics": self.batch.state.copy(),
            "target": self.target.copy(),
            "prev_action": self.prev_action.copy(),
            "object_mass": self.object_mass.copy(),
            "object_friction": self.object_friction.copy(),
            "episode_length": self.episode_length_buf.clone(),
            "last_state": self._last_state.copy(),
            "unstable_resets": self.unstable_resets,
            "rng": self.rng.bit_generator.state,
            "obs": self._obs.clone() if self._obs is not None else None,
        }
        lowlevel = self.lowlevel.state_dict()
        if lowlevel:
            state["lowlevel"] = lowlevel
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict of an env built from the same task and num_envs."""
        if state["physics"].shape != self.batch.state.shape:
            raise ValueError(f"env state for {state['physics'].shape[0]} envs, this env has {self.num_envs}")
        self.batch.state[:] = state["physics"]
        if self._dr:
            self._apply_object_params(
                np.arange(self.num_envs), state["object_mass"], state["object_friction"]
            )
        self.target[:] = state["target"]
        self._mocap[:, 0, :2] = self.target
        self.prev_action[:] = state["prev_action"]
        self.episode_length_buf[:] = state["episode_length"]
        self._last_state = state["last_state"].copy()
        self.unstable_resets = int(state["unstable_resets"])
        self.rng.bit_generator.state = state["rng"]
        self._obs = state["obs"]
        if "lowlevel" in state:
            self.lowlevel.load_state_dict(state["lowlevel"])

    @property
    def unwrapped(self) -> PushEnv:
        """rsl-rl's RND reads `env.unwrapped.step_dt` (Isaac Lab's convention)."""
        return self

    @property
    def step_dt(self) -> float:
        """Seconds of one env step (the HL step)."""
        return self.task.hl_dt

    # ------------------------------------------------------------------ resets

    def _setup_randomization(self) -> None:
        """Expand the model fields that domain randomisation writes per simulation."""
        r = self.task.randomization
        self._dr = r.object_mass is not None or r.object_friction is not None
        if not self._dr:
            return
        b, m, obj = self.batch, self.model, self.task.object
        self._mass = b.expand("body_mass")
        self._inertia = b.expand("body_inertia")
        self._inertia0 = m.body_inertia[self._obody].copy()
        if obj.kind == "box":  # ground friction on the slide and yaw joints and, if isotropic, on tendons
            self._frictionloss = b.expand("dof_frictionloss")
            self._friction_tendons = scene.object_friction_tendons(m)
            if self._friction_tendons.size:
                self._tendon_frictionloss = b.expand("tendon_frictionloss")
        else:
            self._dampers = np.array([m.actuator(a).id for a in scene.CART_DAMPERS])
            self._forcerange = b.expand("actuator_forcerange")
            self._biasprm = b.expand("actuator_biasprm")

    def _randomize(self, ids: np.ndarray) -> None:
        r, obj, n = self.task.randomization, self.task.object, len(ids)
        mass = self.rng.uniform(*r.object_mass, n) if r.object_mass else np.full(n, obj.mass)
        mu = self.rng.uniform(*r.object_friction, n) if r.object_friction else np.full(n, obj.friction)
        self._apply_object_params(ids, mass, mu)

    def _apply_object_params(self, ids: np.ndarray, mass: np.ndarray, mu: np.ndarray) -> None:
        """Write per-simulation object mass and friction into the expanded model fields."""
        obj = self.task.object
        self.object_mass[ids], self.object_friction[ids] = mass, mu
        self._mass[ids, self._obody] = mass
        self._inertia[ids, self._obody] = self._inertia0 * (mass / obj.mass)[:, None]
        if obj.kind == "box":
            joints, tendons = scene.box_friction(obj, mass, mu)
            self._frictionloss[ids, self._ov] = joints
            if self._friction_tendons.size:
                self._tendon_frictionloss[ids[:, None], self._friction_tendons] = tendons
        else:
            limits = np.stack(
                [scene.cart_damper_limits(obj, mi, ui) for mi, ui in zip(mass, mu, strict=True)]
            )
            self._forcerange[ids[:, None], self._dampers, 0] = -limits
            self._forcerange[ids[:, None], self._dampers, 1] = limits
            self._biasprm[ids[:, None], self._dampers, 2] = -scene.cart_damper_gains(limits)
        # body_mass feeds mj_setConst's derived constants (invweights, subtree masses)
        self.batch.set_const(ids)

    def _reset_ids(self, ids: np.ndarray) -> None:
        """Reset simulations ids (sorted ints): new physical parameters, poses and target."""
        ids = np.asarray(ids, dtype=np.int64)
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        if self._dr:
            self._randomize(ids)
        robot, obj, target = sample_initial(self.task, self.rng, len(ids))
        self.lowlevel.set_pose(ids, robot)
        self.lowlevel.reset(ids)
        self._qpos[ids, self._oq] = obj
        self._qvel[ids, self._ov] = 0.0
        self.target[ids] = target
        self._mocap[ids, 0, :2] = target
        self.prev_action[ids] = 0.0
        self.episode_length_buf[torch.from_numpy(ids).to(self.device)] = 0
