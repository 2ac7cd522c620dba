"""WarpPushEnv: PushEnv's batched pushing task on MuJoCo Warp (one `mujoco_warp` Data of N worlds).

See caiman.sim.warp for what differs from the C backend.
"""

from __future__ import annotations

import contextlib
import time
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from caiman.errors import SpecError
from caiman.sim import scene
from caiman.sim.env import MAX_DISTANCE, MAX_SPEED
from caiman.sim.layout import POLICY, STATE
from caiman.sim.spawn import sample_initial
from caiman.sim.warp.lowlevel import WarpGo2, WarpPlanar
from caiman.sim.warp.runtime import (
    _BAD_OVERFLOW,
    _CONTACTS_PER_PAIR,
    _ROWS_PER_CONTACT,
    _STATE_FIELDS,
    mjw,
    randomized_fields,
    wp,
)
from caiman.spec import TaskSpec

if TYPE_CHECKING:
    from caiman.sim.lowlevel.go2_policy import Go2Policy


def _wrap(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to [-pi, pi) (in float64, as PushEnv's numpy does)."""
    return torch.remainder(a.double() + np.pi, 2 * np.pi) - np.pi


class WarpPushEnv(VecEnv):
    """Batched pushing task on MuJoCo Warp: HL commands (vx, vy, wz) in the robot frame every hl_dt."""

    def __init__(
        self,
        task: TaskSpec,
        num_envs: int,
        seed: int | None = None,
        device: str = "cpu",
        nconmax: int | None = None,
        njmax: int | None = None,
        deterministic: bool | None = None,
        graph: bool | None = None,
        lowlevel_policy: Go2Policy | None = None,
    ):
        if task.robot not in ("planar", "go2"):
            raise NotImplementedError(f"WarpPushEnv has no low level {task.robot!r}")
        if task.robot == "go2" and lowlevel_policy is None:
            raise SpecError(
                "robot go2", "no low-level policy given (the C backend's rule: see make_lowlevel)"
            )
        self.task = task
        self.num_envs = n = int(num_envs)
        self.num_actions = 3
        self.max_episode_length = task.episode_steps
        self.device = torch.device(device)
        self._cuda = self.device.type == "cuda"
        self._wpdev = wp.get_device(f"cuda:{self.device.index or 0}" if self._cuda else "cpu")
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.model = m = scene.build_model(task)
        # physics steps per HL step, of the scene's timestep (the Go2's scene steps at its LL's physics_dt)
        self.nstep = round(task.hl_dt / float(self.model.opt.timestep))

        def adr(names, table, kind):
            ids = np.array([table[getattr(m, kind)(x).id] for x in names])
            assert (np.diff(ids) == 1).all(), f"{names} must be contiguous"
            return slice(int(ids[0]), int(ids[0]) + len(names))

        self._oq = adr(scene.OBJECT_JOINTS, m.jnt_qposadr, "joint")
        self._ov = adr(scene.OBJECT_JOINTS, m.jnt_dofadr, "joint")
        self._obody = m.body("object").id
        self._contact_col = int(m.sensor_adr[m.sensor(scene.SENSOR_ROBOT_OBJECT).id])
        dev = self.device
        lim = task.command_limits
        self._limits = torch.tensor([lim.vx, lim.vy, lim.wz], dtype=torch.float64, device=dev)
        nw = len(task.walls)
        walls = np.array([[w.x, w.y, (w.yaw + np.pi) % (2 * np.pi) - np.pi] for w in task.walls]).reshape(-1)
        self._walls = torch.as_tensor(walls, dtype=torch.float64, device=dev).expand(n, 3 * nw)

        # sizes: every pushing pair (robot-object, robot-wall, object-wall) at its most contacts
        pairs = 1 + 2 * nw
        # the Go2 also stands on four feet, and a falling one touches the ground with its trunk or legs
        legged = 4 + 2 * _CONTACTS_PER_PAIR if task.robot == "go2" else 0
        self.nconmax = nconmax or _CONTACTS_PER_PAIR * pairs + legged
        nfriction = int((m.dof_frictionloss > 0).sum() + (m.tendon_frictionloss > 0).sum())
        self.njmax = njmax or nfriction + _ROWS_PER_CONTACT * self.nconmax
        self._dr_fields = randomized_fields(task, m)
        self._friction_tendons = torch.as_tensor(scene.object_friction_tendons(m), device=self.device)
        self._dampers = torch.as_tensor(
            [m.actuator(a).id for a in scene.CART_DAMPERS] if task.object.kind == "cart" else [],
            device=self.device,
        )
        with wp.ScopedDevice(self._wpdev):
            self.wm = mjw.put_model(m, batch_sizes={f: n for f in self._dr_fields})
            # box-box pairs through mujoco_warp's port of C's mjc_BoxBox, not its default GJK/EPA
            # multi-contact path, which picks the other face's normal when two faces are nearly
            # parallel: with it the worst of 64 worlds drifts 1-4 cm from C in 2 s, without 0.4 mm
            self.wm.opt.disableflags |= int(mjw.DisableBit.NATIVECCD)
            # the scene's line-search budget (the Go2's: 20) is reached now and then, as in C, which
            # says nothing: not worth a printed warning per step
            self.wm.opt.warn_overflow &= ~int(mjw.OverflowType.LS_ITERATIONS)
            if deterministic is not None:
                self.wm.opt.deterministic = deterministic
            self.wd = mjw.put_data(m, mujoco.MjData(m), nworld=n, nconmax=self.nconmax, njmax=self.njmax)
            self._samples_wp = wp.zeros((self.nstep, n, m.nsensordata), dtype=float)
            self._reset_mask = torch.zeros(n, dtype=torch.bool, device=dev)
            self._reset_mask_wp = wp.from_torch(self._reset_mask)
        view = wp.to_torch
        d = self.wd
        self._qpos, self._qvel, self._ctrl = view(d.qpos), view(d.qvel), view(d.ctrl)
        self._mocap, self._overflow = view(d.mocap_pos), view(d.overflow)
        self._samples = view(self._samples_wp)  # (nstep, N, nsensordata)
        # sensordata sampled at every physics step of the last HL step, (N, nstep, nsensordata): a view
        self.last_samples = self._samples.permute(1, 0, 2)
        self._mview = {f: view(getattr(self.wm, f)) for f in self._dr_fields}
        self._inertia0 = torch.as_tensor(m.body_inertia[self._obody], dtype=torch.float64, device=dev)
        self.lowlevel = WarpPlanar(self) if task.robot == "planar" else WarpGo2(self, lowlevel_policy)

        self.cfg = {
            "task": task.model_dump(mode="json"),
            "num_envs": n,
            "seed": seed,
            "backend": "warp",
            "device": str(self.device),
            "lowlevel": self.lowlevel.name,
            "nconmax": self.nconmax,
            "njmax": self.njmax,
        }
        if self.lowlevel.source:
            self.cfg["lowlevel_policy"] = self.lowlevel.source
        self.target = torch.zeros(n, 2, dtype=torch.float64, device=dev)
        self.prev_action = torch.zeros(n, 3, dtype=torch.float64, device=dev)
        self.physics_s = 0.0  # wall time inside the physics (synchronised on CUDA)
        self.object_mass = np.full(n, task.object.mass)
        self.object_friction = np.full(n, task.object.friction)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.unstable_resets = 0
        # one captured graph per HL step: by default on CUDA (with warp's mempool); graph=True on the CPU
        # device too (warp >= 1.20 replays CPU graphs: ~10x faster at 64 worlds, bit-identical to eager)
        self._use_graph = (self._cuda if graph is None else graph) and (
            not self._cuda or wp.is_mempool_enabled(self._wpdev)
        )
        self._graphs: dict[str, object] = {}
        self._graph_args: dict[str, tuple[int, int]] = {}
        stream = wp.get_stream(self._wpdev).cuda_stream if self._cuda else None
        self._stream = torch.cuda.ExternalStream(stream, device=dev) if self._cuda else None
        self._obs: TensorDict | None = None
        self.reset()

    # ------------------------------------------------------------------ sizes

    @property
    def obs_dims(self) -> dict[str, int]:
        """Width of each observation group."""
        nw = len(self.task.walls)
        return {
            "policy": POLICY.width(nw),
            "critic": POLICY.width(nw),
            "state": STATE.width,
            "object": 2,
            "full": self.lowlevel.joint_width + 6 + 2 + 3 * nw,
        }

    # ------------------------------------------------------------------ VecEnv

    def reset(self) -> TensorDict:
        """Reset every env; returns the observations."""
        with self._ordered():
            self._reset_ids(torch.arange(self.num_envs, device=self.device))
            self._obs = self._observations()
        return self._obs

    def get_observations(self) -> TensorDict:
        assert self._obs is not None
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One HL step: clip the commands, run the physics, score, reset finished envs."""
        with self._ordered():
            return self._step(actions)

    def _step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        cmd = actions.detach().to(self.device, torch.float64).reshape(self.num_envs, 3)
        finite = torch.isfinite(cmd).all(dim=1)
        cmd = torch.where(finite[:, None], cmd, 0.0)  # an env with a NaN command stands still
        cmd = torch.clamp(cmd, -self._limits, self._limits)

        tp = time.perf_counter()
        fell = self.lowlevel.advance(cmd)
        if self._cuda:
            wp.synchronize_device(self._wpdev)
        self.physics_s += time.perf_counter() - tp
        unstable = self._unstable()
        if fell is not None:  # a fallen legged robot is reset like an unstable world
            unstable |= fell
        contact = (self._samples[:, :, self._contact_col] > 0).any(dim=0)

        state = self._state()
        s = state[0]
        dist = torch.hypot(s[:, 3] - self.target[:, 0], s[:, 4] - self.target[:, 1])
        success = (dist < self.task.success_threshold) & ~unstable
        if unstable.any():  # a finite stand-in: consumers filter these rows by extras["unstable"]
            s[unstable] = self._last_state[unstable]
            dist[unstable] = torch.linalg.norm(s[unstable, STATE.object_xy] - self.target[unstable], dim=1)

        out = self._out_of_bounds(s) & ~unstable
        # in place: cmd may be an inference tensor (the rollout), and load_state_dict writes into this
        self.prev_action.copy_(cmd)
        self.episode_length_buf += 1
        timeouts = (self.episode_length_buf >= self.max_episode_length) & ~unstable & ~out
        dones = timeouts | unstable | out
        done_ids = torch.nonzero(dones).flatten()
        if done_ids.numel():
            self._reset_ids(done_ids)
            self._obs = self._observations()
        else:
            self._obs = self._observations(state)
        n_unstable = int(unstable.sum())
        self.unstable_resets += n_unstable

        log = {"env/unstable_resets": float(n_unstable), "env/contact_rate": float(contact.float().mean())}
        if self.task.arena is not None:
            log["env/out_of_bounds"] = float(out.sum())
        if fell is not None:
            log["env/falls"] = float(fell.sum())
        if not finite.all():
            log["env/nonfinite_actions"] = float((~finite).sum())
        if timeouts.any():
            log["env/episode_success"] = float(success[timeouts].float().mean())
            log["env/final_distance"] = float(dist[timeouts].mean())
        next_state = s.float()
        extras = {
            "time_outs": timeouts,
            "success": success,
            "achieved_velocity": next_state[:, STATE.robot_velocity].clone(),
            "next_state": next_state,
            "contact": contact,
            "final_distance": dist.float(),
            "unstable": unstable,
            "out_of_bounds": out,
            "log": log,
        }
        return self._obs, success.float(), dones.long(), extras

    def _out_of_bounds(self, s: torch.Tensor) -> torch.Tensor:
        """Envs whose object centre (in state rows `s`) has left the task's arena (none without one)."""
        arena = self.task.arena
        if arena is None:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        x, y = s[:, 3], s[:, 4]
        inside = (x >= arena.x[0]) & (x <= arena.x[1]) & (y >= arena.y[0]) & (y <= arena.y[1])
        return ~inside

    def sensor_columns(self, name: str) -> slice:
        """Columns of a named sensor in `last_samples`."""
        sid = self.model.sensor(name).id
        adr = int(self.model.sensor_adr[sid])
        return slice(adr, adr + int(self.model.sensor_dim[sid]))

    def place(self, ids, robot=None, obj=None, target=None) -> TensorDict:
        """Put envs ids at rest at given poses (x, y, yaw) and target (x, y); for scripted runs and tests."""
        ids = torch.as_tensor(np.asarray(ids, dtype=np.int64), device=self.device)
        with self._ordered():
            if robot is not None:
                self.lowlevel.set_pose(ids, np.broadcast_to(robot, (len(ids), 3)))
            if obj is not None:
                self._qpos[ids, self._oq] = self._f32(np.broadcast_to(obj, (len(ids), 3)))
                self._qvel[ids, self._ov] = 0.0
            if target is not None:
                self.target[ids] = torch.as_tensor(np.broadcast_to(target, (len(ids), 2)), device=self.device)
                self._mocap[ids, 0, :2] = self.target[ids].float()
            self._obs = self._observations()
        return self._obs

    # ------------------------------------------------------------------ physics

    def _substeps(self, steps: int, dest: wp.array) -> None:
        """`steps` warp steps, sensordata recorded after each into dest[k]."""
        for k in range(steps):
            mjw.step(self.wm, self.wd)
            wp.copy(dest[k], self.wd.sensordata)

    def _run_physics(self, key: str, steps: int, dest: wp.array) -> None:
        """_substeps(steps, dest), as the captured graph `key` once it exists (a graph replays the
        steps and destination it was captured with, so a key always comes with the same ones)."""
        assert self._graph_args.setdefault(key, (steps, dest.ptr)) == (steps, dest.ptr), key
        with wp.ScopedDevice(self._wpdev):
            if not self._use_graph:
                self._substeps(steps, dest)  # eager
                return
            # capture and replay are tested on the CPU device; on CUDA they are UNTESTED (no GPU where
            # this was written): conditional graph nodes (the solver's loops) need a CUDA driver >= 12.4
            if key not in self._graphs:
                snapshot = self._physics_state()
                overflow = self._overflow.clone()
                sensors = wp.to_torch(dest).clone()
                self._substeps(steps, dest)  # warm-up: loads every module before the capture
                self._load_physics(snapshot)
                self._overflow.copy_(overflow)
                wp.to_torch(dest).copy_(sensors)
                with wp.ScopedCapture(device=self._wpdev) as capture:
                    self._substeps(steps, dest)
                self._graphs[key] = capture.graph
            wp.capture_launch(self._graphs[key])

    @contextlib.contextmanager
    def _ordered(self):
        """On CUDA, run this env's torch ops on warp's stream, ordered after and before the caller's."""
        if self._stream is None:
            yield
            return
        caller = torch.cuda.current_stream(self.device)
        self._stream.wait_stream(caller)
        with torch.cuda.stream(self._stream):
            yield
        caller.wait_stream(self._stream)

    def _unstable(self) -> torch.Tensor:
        """Worlds that produced NaN or runaway states, or whose contact/constraint buffers overflowed."""
        bad = ~(self._qvel.abs() <= MAX_SPEED).all(dim=1)
        bad |= ~(self._qpos.abs() <= MAX_DISTANCE).all(dim=1)
        return bad | ((self._overflow & _BAD_OVERFLOW) != 0)

    # ------------------------------------------------------------------ state

    def object_pose(self) -> np.ndarray:
        """Object world poses (x, y, yaw), yaw wrapped, (N, 3) float64 (on the host, as PushEnv's)."""
        p = self._qpos[:, self._oq].double()
        p[:, 2] = _wrap(p[:, 2])
        return p.cpu().numpy()

    def _state(self) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """s_h (N, 12) float64: robot pose, object pose, robot (vx, vy, wz), object velocity; yaws
        wrapped. With it the robot's world linear and angular velocities (N, 3) each, which the
        observations use too."""
        s = torch.empty(self.num_envs, STATE.width, dtype=torch.float64, device=self.device)
        s[:, STATE.robot_pose] = self.lowlevel.pose()
        s[:, STATE.object_pose] = self._qpos[:, self._oq].double()
        lin, ang = self.lowlevel.velocity()
        v = STATE.robot_velocity
        s[:, v.start : v.start + 2] = lin[:, :2]  # vx, vy in the world frame
        s[:, v.stop - 1] = ang[:, 2]  # wz
        s[:, STATE.object_velocity] = self._qvel[:, self._ov].double()
        s[:, [STATE.robot_yaw, STATE.object_yaw]] = _wrap(s[:, [STATE.robot_yaw, STATE.object_yaw]])
        return s, (lin, ang)

    def _observations(
        self, state: tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]] | None = None
    ) -> TensorDict:
        """The observation groups; state is _state()'s when the caller has it and no env was reset since."""
        s, (lin, ang) = self._state() if state is None else state
        self._last_state = s
        n = self.num_envs
        poses = s[:, STATE.robot_pose.start : STATE.object_pose.stop]  # robot and object: adjacent in s_h
        policy = torch.cat([lin, ang, poses, self.target, self.prev_action, self._walls], dim=1).float()
        robot = self.lowlevel.joint_state(s[:, STATE.robot_pose])
        full = torch.cat(
            [robot, s[:, STATE.object_pose], s[:, STATE.object_velocity], self.target, self._walls], dim=1
        )
        return TensorDict(
            {
                "policy": policy,
                "critic": policy.clone(),
                "state": s.float(),
                "object": s[:, STATE.object_xy].float(),
                "full": full.float(),
            },
            batch_size=[n],
            device=self.device,
        )

    # ------------------------------------------------------------------ checkpoints

    def _physics_state(self) -> dict[str, torch.Tensor]:
        out = {
            f: wp.to_torch(getattr(self.wd, f)).clone()
            for f in _STATE_FIELDS.split()
            if getattr(self.wd, f).size
        }
        out.update({f"model.{f}": t.clone() for f, t in self._mview.items()})
        return out

    def _load_physics(self, state: dict[str, torch.Tensor]) -> None:
        for key, value in state.items():
            arr = getattr(self.wm, key[6:]) if key.startswith("model.") else getattr(self.wd, key)
            wp.to_torch(arr).copy_(value)

    def state_dict(self) -> dict:
        """Everything that determines the next steps: physics rows (with the randomised model rows and
        their derived constants), per-env parameters, buffers and the RNG; tensors on the host."""
        with self._ordered():
            physics = {k: v.cpu() for k, v in self._physics_state().items()}
        return {
            "physics": physics,
            "target": self.target.cpu().clone(),  # .cpu() of a CPU tensor is the live tensor
            "prev_action": self.prev_action.cpu().clone(),
            "object_mass": self.object_mass.copy(),
            "object_friction": self.object_friction.copy(),
            "episode_length": self.episode_length_buf.cpu().clone(),
            "last_state": self._last_state.cpu().clone(),
            "unstable_resets": self.unstable_resets,
            "rng": self.rng.bit_generator.state,
            "obs": self._obs.clone() if self._obs is not None else None,
            **({"lowlevel": ll} if (ll := self.lowlevel.state_dict()) else {}),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict of an env built from the same task and num_envs."""
        if state["physics"]["qpos"].shape != self._qpos.shape:
            raise ValueError(
                f"env state for {state['physics']['qpos'].shape[0]} envs, this env has {self.num_envs}"
            )
        dev = self.device
        with self._ordered():
            self._load_physics({k: v.to(dev) for k, v in state["physics"].items()})
            self.target[:] = state["target"].to(dev)
            self.prev_action[:] = state["prev_action"].to(dev)
            self.episode_length_buf[:] = state["episode_length"].to(dev)
            self._last_state = state["last_state"].to(dev).clone()
            self._obs = state["obs"].to(dev) if state["obs"] is not None else None
        self.object_mass[:] = state["object_mass"]
        self.object_friction[:] = state["object_friction"]
        self.unstable_resets = int(state["unstable_resets"])
        self.rng.bit_generator.state = state["rng"]
        if "lowlevel" in state:
            self.lowlevel.load_state_dict(state["lowlevel"])

    @property
    def unwrapped(self) -> WarpPushEnv:
        return self

    @property
    def step_dt(self) -> float:
        """Seconds of one env step (the HL step)."""
        return self.task.hl_dt

    # ------------------------------------------------------------------ resets

    def _randomize(self, ids: torch.Tensor) -> None:
        r, obj, n = self.task.randomization, self.task.object, len(ids)
        mass = self.rng.uniform(*r.object_mass, n) if r.object_mass else np.full(n, obj.mass)
        mu = self.rng.uniform(*r.object_friction, n) if r.object_friction else np.full(n, obj.friction)
        self._apply_object_params(ids, mass, mu)

    def _apply_object_params(self, ids, mass: np.ndarray, mu: np.ndarray) -> None:
        """Write per-world object mass and friction into the batched model rows, then their constants."""
        ids = torch.as_tensor(ids, device=self.device)
        obj, v, host = self.task.object, self._mview, ids.cpu().numpy()
        self.object_mass[host], self.object_friction[host] = mass, mu
        v["body_mass"][ids, self._obody] = self._f32(mass)
        v["body_inertia"][ids, self._obody] = (self._inertia0 * self._t(mass / obj.mass)[:, None]).float()
        if obj.kind == "box":
            joints, tendons = scene.box_friction(obj, mass, mu)
            v["dof_frictionloss"][ids, self._ov] = self._f32(joints)
            if self._friction_tendons.numel():
                v["tendon_frictionloss"][ids[:, None], self._friction_tendons] = self._f32(tendons)
        else:
            limits = self._t(
                np.stack([scene.cart_damper_limits(obj, a, b) for a, b in zip(mass, mu, strict=True)])
            )
            rows = (ids[:, None], self._dampers)
            v["actuator_forcerange"][rows + (0,)] = (-limits).float()
            v["actuator_forcerange"][rows + (1,)] = limits.float()
            v["actuator_biasprm"][rows + (2,)] = self._f32(-scene.cart_damper_gains(limits.cpu().numpy()))
        with wp.ScopedDevice(self._wpdev):  # all worlds; the unchanged ones recompute the same values
            mjw.set_const(
                self.wm, self.wd, groups=mjw.SetConstGroup.FIXED | mjw.SetConstGroup.INERT0, restore=False
            )

    def _reset_ids(self, ids: torch.Tensor) -> None:
        """Reset worlds ids (sorted, on the device): new physical parameters, poses and target."""
        self._reset_mask.zero_()
        self._reset_mask[ids] = True
        with wp.ScopedDevice(self._wpdev):
            mjw.reset_data(self.wm, self.wd, reset=self._reset_mask_wp)
        if self._dr_fields:
            self._randomize(ids)
        robot, obj, target = sample_initial(self.task, self.rng, len(ids))
        self.lowlevel.set_pose(ids, robot)
        self.lowlevel.reset(ids)
        self._qpos[ids, self._oq] = self._f32(obj)
        self._qvel[ids, self._ov] = 0.0
        self.target[ids] = self._t(target)
        self._mocap[ids, 0, :2] = self._f32(target)
        self.prev_action[ids] = 0.0
        self.episode_length_buf[ids] = 0

    def _t(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float64), device=self.device)

    def _f32(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float32), device=self.device)
