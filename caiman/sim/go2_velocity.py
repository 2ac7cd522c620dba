"""Go2VelocityEnv: N Go2 velocity-tracking simulations on one `mujoco.batch.Batch`, as an rsl-rl VecEnv.

One env step is one 0.02 s control step: the actions (12 joint-target offsets) set the PD position
servos' ctrl, then one `Batch.rollout` call runs the 4 physics steps of every simulation (GIL
released, no Python per env or per physics step) and records the contact sensors after each
substep. Everything around it (observations, rewards, terminations, commands, pushes, domain
randomisation, resets) is vectorised numpy on the batch's bound arrays.

Action: joint targets = nominal + action_scale * clip(action, +-action_clip), nominal the holding
targets of caiman.sim.robots.go2 (the standing angles plus the PD sag under the robot's weight) by default,
so a zero action stands.

Observation groups (float32):
- "policy" (48): the paper's Table I LL observation in legged_gym's order (OBS_LAYOUT): base linear
  velocity and angular velocity in the base frame, projected gravity, the command (vx, vy, wz),
  joint angles relative to the standing angles, joint velocities, the previous (clipped) action;
  with uniform noise (spec.noise) when the env adds noise.
- "critic" (56): the same without noise, then privileged values: friction, added base mass, PD
  scale, base height, four foot contacts.
The clean policy observation, the joint targets and the fall test are pure functions
(policy_observation, joint_targets, falls, in caiman.sim.go2_velocity_terms) that the HL's Go2 low level (caiman.sim.lowlevel.go2)
calls too, so a policy runs under the HL on exactly the inputs it was trained on.

step() returns (obs, rewards, dones, extras). rewards = control_dt * sum(weight * term) over the
spec's reward terms (REWARDS: named functions of a StepState, in caiman.sim.go2_velocity_terms). dones (long) marks envs whose episode
ended at this step (fall, instability or timeout); they are reset inside step, so obs are
post-reset. extras describe the step before any reset: time_outs (for value bootstrapping), fell,
unstable, episode_length (control steps, this one included), command (the command the step
tracked), tracking_error (command - measured (vx, vy, wz) in the base frame), reward_terms ({name:
weighted per-step term}) and log (scalar floats). Rows of unstable envs are zeroed.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from caiman.sim.go2_velocity_terms import (
    CRITIC_DIM,
    MAX_DISTANCE,
    MAX_SPEED,
    POLICY_DIM,
    REWARDS,
    StepState,
    falls,
    joint_targets,
    lowlevel_model,
    nominal_targets,
    policy_observation,
    quat_to_matrix,
    zero_nonfinite,
)
from caiman.sim.robots import go2
from caiman.sim.robots.go2 import FLOOR, FOOT_SENSORS, TRUNK_SENSOR
from caiman.spec.lowlevel import LowLevelSpec

# --------------------------------------------------------------------------- env


class Go2VelocityEnv(VecEnv):
    """Batched Go2 base-velocity tracking; actions are 12 joint-target offsets every control_dt."""

    def __init__(
        self,
        spec: LowLevelSpec,
        num_envs: int | None = None,
        seed: int | None = None,
        nthread: int | None = None,
        *,
        randomize: bool = True,
        pushes: bool = True,
        noise: bool = True,
        device: str = "cpu",
    ):
        self.spec = spec
        self.num_envs = int(num_envs or spec.train.num_envs)
        self.num_actions = 12
        self.dt = spec.timing.control_dt
        self.substeps = spec.timing.substeps
        self.max_episode_length = spec.timing.episode_steps
        self.device = torch.device(device)
        self.seed = spec.seed if seed is None else seed
        self.rng = np.random.default_rng(self.seed)
        self.randomize = randomize
        self.pushes = pushes and spec.randomization.push_interval_s is not None
        self.noise = noise
        self.model = lowlevel_model(spec)
        nthread = nthread or spec.train.nthread or os.cpu_count() or 1
        self.batch = mjbatch.Batch(self.model, self.num_envs, min(nthread, self.num_envs))
        self.cfg = {
            "lowlevel": spec.model_dump(mode="json"),
            "num_envs": self.num_envs,
            "seed": self.seed,
            "nthread": self.batch.nthread,
        }
        m = self.model
        n = self.num_envs
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._time = self.batch.bind("time")
        self._force = self.batch.bind("actuator_force")
        self._key = m.key("stand").id
        self._foot_cols = np.array([int(m.sensor_adr[m.sensor(s).id]) for s in FOOT_SENSORS])
        self._trunk_col = int(m.sensor_adr[m.sensor(TRUNK_SENSOR).id])
        self._out = {"sensordata": np.empty((n, self.substeps, m.nsensordata))}
        self._base = m.body(go2.BASE_BODY).id
        self._friction_geoms = np.array([m.geom(g).id for g in (FLOOR, *go2.FOOT_GEOMS)])

        self.stand_joints = go2.standing_joints()
        self.nominal = nominal_targets(spec.control, m)
        lo, hi = go2.joint_ranges().T
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * spec.rewards.soft_joint_limit
        self._soft = (mid - half, mid + half)
        self._weights = {k: w for k, w in spec.rewards.weights.items() if w != 0.0}
        nz = spec.noise
        self._noise_scale = np.concatenate(
            [
                np.full(3, nz.lin_vel),
                np.full(3, nz.ang_vel),
                np.full(3, nz.gravity),
                np.zeros(3),
                np.full(12, nz.joint_pos),
                np.full(12, nz.joint_vel),
                np.zeros(12),
            ]
        )
        self._setup_randomization()

        self.command = np.zeros((n, 3))
        self.action = np.zeros((n, 12))
        self.prev_joint_vel = np.zeros((n, 12))
        self.air_time = np.zeros((n, 4))
        self.last_contact = np.zeros((n, 4), bool)
        self.contact = np.zeros((n, 4), bool)
        self.command_timer = np.zeros(n, np.int64)
        self.push_timer = np.zeros(n, np.int64)
        self.friction = np.ones(n)
        self.added_mass = np.zeros(n)
        self.pd_scale = np.ones(n)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        self.unstable_resets = 0
        self._obs: TensorDict | None = None
        self.reset()

    # ------------------------------------------------------------------ VecEnv

    @property
    def obs_dims(self) -> dict[str, int]:
        return {"policy": POLICY_DIM, "critic": CRITIC_DIM}

    def reset(self) -> TensorDict:
        """Reset every env; returns the observations."""
        self._reset_ids(np.arange(self.num_envs))
        self._obs = self._observations()
        return self._obs

    def get_observations(self) -> TensorDict:
        assert self._obs is not None
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One control step: set the PD targets, run the physics, score, reset finished envs."""
        n, spec = self.num_envs, self.spec
        a, finite = zero_nonfinite(actions.detach().to("cpu", torch.float64).numpy().reshape(n, 12))
        a, targets = joint_targets(a, self.nominal, spec.control)
        self._ctrl[:] = targets  # MuJoCo clamps to ctrlrange

        t0 = self._time.copy()
        failed = np.zeros(n, bool)
        try:
            out = self.batch.rollout(self.substeps, record=("sensordata",), out=self._out)
        except mjbatch.SimulationError as err:
            failed[err.ids] = True
            out = self._out
        samples = out["sensordata"]
        unstable = failed | self._unstable(t0)

        q = self._qpos[:, 7:19]
        dq = self._qvel[:, 6:18]
        rot = quat_to_matrix(self._qpos[:, 3:7])
        lin = np.einsum("nji,nj->ni", rot, self._qvel[:, 0:3])  # world -> base frame
        ang = self._qvel[:, 3:6].copy()  # the free joint's angular velocity is in the base frame
        grav = -rot[:, 2, :]
        height = self._qpos[:, 2].copy()

        contact = (samples[:, :, self._foot_cols] > 0).any(axis=1)
        trunk = (samples[:, :, self._trunk_col] > 0).any(axis=1)
        # feet air time as legged_gym: contact filtered with the last step's, reward at touch-down
        filt = contact | self.last_contact
        self.last_contact = contact
        first = (self.air_time > 0) & filt
        self.air_time += self.dt
        air_at_touchdown = self.air_time.copy()
        self.air_time *= ~filt
        self.contact = contact

        fell = falls(spec.termination, rot, height, trunk)
        fell &= ~unstable

        state = StepState(
            lin_vel=lin,
            ang_vel=ang,
            gravity=grav,
            base_height=height,
            command=self.command.copy(),
            joint_pos=q,
            joint_vel=dq,
            prev_joint_vel=self.prev_joint_vel,
            torque=self._force,
            action=a,
            prev_action=self.action,
            first_contact=first,
            air_time=air_at_touchdown,
            fell=fell,
            stand_joints=self.stand_joints,
            soft_lo=self._soft[0],
            soft_hi=self._soft[1],
            dt=self.dt,
        )
        rewards, terms = self._rewards(state)
        if unstable.any():
            rewards[unstable] = 0.0
            for v in terms.values():
                v[unstable] = 0.0
        error = state.command - np.stack([lin[:, 0], lin[:, 1], ang[:, 2]], axis=1)
        if unstable.any():
            error[unstable] = 0.0

        self.action = a
        self.prev_joint_vel = dq.copy()
        self.episode_length_buf += 1
        timeouts = (self.episode_length_buf >= self.max_episode_length).cpu().numpy() & ~unstable & ~fell
        dones = timeouts | fell | unstable

        self.command_timer -= 1
        redraw = np.flatnonzero((self.command_timer <= 0) & ~dones)
        if redraw.size:
            self._sample_commands(redraw)
        if self.pushes:
            self.push_timer -= 1
            push = np.flatnonzero((self.push_timer <= 0) & ~dones)
            if push.size:
                v = self.spec.randomization.push_velocity
                self._qvel[push, 0:2] = self.rng.uniform(-v, v, (push.size, 2))
                self._draw_push_timer(push)

        lengths = self.episode_length_buf.clone()
        done_ids = np.flatnonzero(dones)
        if done_ids.size:
            self._reset_ids(done_ids)
        self.unstable_resets += int(unstable.sum())
        self._obs = self._observations()

        dev = self.device
        log = {f"reward/{k}": float(v.mean()) for k, v in terms.items()}
        log["env/fall_per_step"] = float(fell.mean())
        log["env/unstable_resets"] = float(unstable.sum())
        if not finite.all():
            log["env/nonfinite_actions"] = float((~finite).sum())
        extras = {
            "time_outs": torch.from_numpy(timeouts).to(dev),
            "fell": torch.from_numpy(fell).to(dev),
            "unstable": torch.from_numpy(unstable).to(dev),
            "episode_length": lengths,
            "command": self._tensor(state.command),
            "tracking_error": self._tensor(error),
            "reward_terms": {k: self._tensor(v) for k, v in terms.items()},
            "log": log,
        }
        rew = torch.from_numpy(rewards.astype(np.float32)).to(dev)
        return self._obs, rew, torch.from_numpy(dones.astype(np.int64)).to(dev), extras

    def _rewards(self, s: StepState) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Per-step reward and its weighted terms (each control_dt * weight * term)."""
        r = self.spec.rewards
        terms = {name: self.dt * w * REWARDS[name](s, r) for name, w in self._weights.items()}
        total = np.zeros(self.num_envs)
        for name, v in terms.items():
            if name != "termination":
                total += v
        if r.only_positive:
            np.clip(total, 0.0, None, out=total)
        if "termination" in terms:
            total += terms["termination"]
        return total, terms

    def _unstable(self, t0: np.ndarray) -> np.ndarray:
        """Simulations that stopped (time did not advance by control_dt), blew up or went NaN."""
        bad = np.abs(self._time - t0 - self.dt) > 0.5 * self.spec.timing.physics_dt
        bad |= ~(np.abs(self._qvel) <= MAX_SPEED).all(axis=1)
        bad |= ~(np.abs(self._qpos) <= MAX_DISTANCE).all(axis=1)
        return bad

    # ------------------------------------------------------------------ observations

    def _observations(self) -> TensorDict:
        n = self.num_envs
        clean = policy_observation(self._qpos, self._qvel, self.command, self.action, self.stand_joints)
        policy = clean
        if self.noise:
            policy = clean + self.rng.uniform(-1.0, 1.0, clean.shape) * self._noise_scale
        privileged = np.column_stack(
            [self.friction, self.added_mass, self.pd_scale, self._qpos[:, 2], self.contact.astype(np.float64)]
        )
        critic = np.concatenate([clean, privileged], axis=1)
        return TensorDict(
            {"policy": self._tensor(policy), "critic": self._tensor(critic)},
            batch_size=[n],
            device=self.device,
        )

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)

    # ------------------------------------------------------------------ resets and randomisation

    def _setup_randomization(self) -> None:
        r = self.spec.randomization
        self._dr_friction = self.randomize and r.friction is not None
        self._dr_mass = self.randomize and r.added_mass is not None
        self._dr_pd = self.randomize and r.pd_scale is not None
        b, m = self.batch, self.model
        if self._dr_friction:
            self._geom_friction = b.expand("geom_friction")
        if self._dr_mass:
            self._body_mass = b.expand("body_mass")
            self._body_inertia = b.expand("body_inertia")
            self._mass0 = float(m.body_mass[self._base])
            self._inertia0 = m.body_inertia[self._base].copy()
        if self._dr_pd:
            self._gainprm = b.expand("actuator_gainprm")
            self._biasprm = b.expand("actuator_biasprm")
            self._kp0 = m.actuator_gainprm[:, 0].copy()
            self._kd0 = -m.actuator_biasprm[:, 2].copy()

    def _apply_params(self, ids: np.ndarray, friction: np.ndarray, mass: np.ndarray, pd: np.ndarray) -> None:
        """Write per-simulation friction, added base mass and PD scale into the expanded model fields."""
        self.friction[ids], self.added_mass[ids], self.pd_scale[ids] = friction, mass, pd
        if self._dr_friction:
            # MuJoCo takes the larger friction of two geoms: floor and feet alike make it `friction`
            self._geom_friction[ids[:, None], self._friction_geoms, 0] = friction[:, None]
        if self._dr_mass:
            total = self._mass0 + mass
            self._body_mass[ids, self._base] = total
            self._body_inertia[ids, self._base] = self._inertia0 * (total / self._mass0)[:, None]
            self.batch.set_const(ids)  # body_mass feeds mj_setConst's derived constants
        if self._dr_pd:
            kp = self._kp0 * pd[:, None]
            self._gainprm[ids, :, 0] = kp
            self._biasprm[ids, :, 1] = -kp
            self._biasprm[ids, :, 2] = -self._kd0 * pd[:, None]

    def _randomize(self, ids: np.ndarray) -> None:
        r, k = self.spec.randomization, len(ids)
        friction = self.rng.uniform(*r.friction, k) if self._dr_friction else np.ones(k)
        mass = self.rng.uniform(*r.added_mass, k) if self._dr_mass else np.zeros(k)
        pd = self.rng.uniform(*r.pd_scale, k) if self._dr_pd else np.ones(k)
        self._apply_params(ids, friction, mass, pd)

    def _sample_commands(self, ids: np.ndarray) -> None:
        c, k = self.spec.commands, len(ids)
        cmd = np.stack(
            [self.rng.uniform(*c.vx, k), self.rng.uniform(*c.vy, k), self.rng.uniform(*c.wz, k)], 1
        )
        cmd[np.hypot(cmd[:, 0], cmd[:, 1]) < c.zero_below, :2] = 0.0
        cmd[self.rng.random(k) < c.standing_fraction] = 0.0
        self.command[ids] = cmd
        self.command_timer[ids] = np.maximum(1, np.round(self.rng.uniform(*c.resample_s, k) / self.dt))

    def _draw_push_timer(self, ids: np.ndarray) -> None:
        interval = self.spec.randomization.push_interval_s
        self.push_timer[ids] = np.maximum(1, np.round(self.rng.uniform(*interval, len(ids)) / self.dt))

    def _reset_ids(self, ids: np.ndarray) -> None:
        """Reset simulations ids: new physical parameters, standing at a random yaw, a new command."""
        ids = np.asarray(ids, dtype=np.int64)
        self.batch.reset(ids, keyframe=self._key, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._randomize(ids)
        yaw = self.rng.uniform(-np.pi, np.pi, len(ids))
        self._qpos[ids, 3:7] = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
        self._ctrl[ids] = self.nominal
        self.batch.forward(ids)
        self._sample_commands(ids)
        if self.pushes:
            self._draw_push_timer(ids)
        self.action[ids] = 0.0
        self.prev_joint_vel[ids] = 0.0
        self.air_time[ids] = 0.0
        self.last_contact[ids] = False
        self.contact[ids] = True  # it starts standing on four feet
        self.episode_length_buf[torch.from_numpy(ids).to(self.device)] = 0

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict:
        """Everything that determines the next steps: physics rows, per-env parameters, buffers, RNG."""
        return {
            "physics": self.batch.state.copy(),
            "ctrl": self._ctrl.copy(),
            "friction": self.friction.copy(),
            "added_mass": self.added_mass.copy(),
            "pd_scale": self.pd_scale.copy(),
            "command": self.command.copy(),
            "action": self.action.copy(),
            "prev_joint_vel": self.prev_joint_vel.copy(),
            "air_time": self.air_time.copy(),
            "last_contact": self.last_contact.copy(),
            "contact": self.contact.copy(),
            "command_timer": self.command_timer.copy(),
            "push_timer": self.push_timer.copy(),
            "episode_length": self.episode_length_buf.clone(),
            "unstable_resets": self.unstable_resets,
            "rng": self.rng.bit_generator.state,
            "obs": self._obs.clone() if self._obs is not None else None,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict of an env built from the same spec and num_envs."""
        if state["physics"].shape != self.batch.state.shape:
            raise ValueError(f"env state for {state['physics'].shape[0]} envs, this env has {self.num_envs}")
        self.batch.state[:] = state["physics"]
        self._ctrl[:] = state["ctrl"]
        self._apply_params(
            np.arange(self.num_envs), state["friction"], state["added_mass"], state["pd_scale"]
        )
        for name in (
            "command",
            "action",
            "prev_joint_vel",
            "air_time",
            "last_contact",
            "contact",
            "command_timer",
            "push_timer",
        ):
            getattr(self, name)[:] = state[name]
        self.episode_length_buf[:] = state["episode_length"]
        self.unstable_resets = int(state["unstable_resets"])
        self.rng.bit_generator.state = state["rng"]
        self._obs = state["obs"]

    @property
    def unwrapped(self) -> Go2VelocityEnv:
        return self

    @property
    def step_dt(self) -> float:
        """Seconds of one env step (the control step)."""
        return self.dt
