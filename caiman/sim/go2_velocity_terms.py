"""The Go2 velocity-tracking task's terms: its model, observation layout, reward terms and the pure
functions of the Go2's state that both its env (caiman.sim.go2_velocity) and the HL's Go2 low level
(caiman.sim.lowlevel.go2) use: the policy observation, the joint targets and the fall test.

Reward terms are named functions of a StepState (REWARDS, named as in Isaac Lab / mjlab), weighted by
the spec's `rewards` table (caiman.spec.lowlevel.RewardSpec). numpy and MuJoCo only: no torch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from caiman.sim.robots import go2
from caiman.sim.robots.go2 import ground_contact_sensors
from caiman.spec.lowlevel import REWARD_TERMS, ControlSpec, LowLevelSpec, RewardSpec, TerminationSpec

MAX_SPEED = 100.0  # m/s or rad/s: any qvel faster than this is an instability
MAX_DISTANCE = 1e4  # m: any |qpos| beyond this is an instability

OBS_LAYOUT = {
    "base_lin_vel": slice(0, 3),
    "base_ang_vel": slice(3, 6),
    "projected_gravity": slice(6, 9),
    "command": slice(9, 12),
    "joint_pos": slice(12, 24),
    "joint_vel": slice(24, 36),
    "prev_action": slice(36, 48),
}
POLICY_DIM = 48
PRIVILEGED = ("friction", "added_mass", "pd_scale", "base_height", *(f"contact_{leg}" for leg in go2.LEGS))
CRITIC_DIM = POLICY_DIM + len(PRIVILEGED)


def lowlevel_mjcf(spec: LowLevelSpec) -> str:
    """The Go2's standalone MJCF at the spec's timestep and gains, plus foot and trunk contact sensors."""
    solver = go2.SolverSettings(timestep=spec.timing.physics_dt)
    xml = go2.go2_mjcf(solver, kp=spec.control.kp, kd=spec.control.kd)
    sensors = ground_contact_sensors()
    block = "  <sensor>\n    " + "\n    ".join(sensors) + "\n  </sensor>\n"
    head, sep, tail = xml.rpartition("</mujoco>")
    return head + block + sep + tail


def lowlevel_model(spec: LowLevelSpec) -> mujoco.MjModel:
    """The compiled model; its keyframe 'stand' holds the pose (go2.holding_ctrl)."""
    model = mujoco.MjModel.from_xml_string(lowlevel_mjcf(spec))
    model.key_ctrl[0] = go2.holding_ctrl(model)
    return model


# --------------------------------------------------------------------------- rewards


@dataclass
class StepState:
    """What the reward terms read after one control step, (N, ...) float64 arrays in the base frame."""

    lin_vel: np.ndarray  # (N, 3) m/s
    ang_vel: np.ndarray  # (N, 3) rad/s
    gravity: np.ndarray  # (N, 3) projected gravity, unit
    base_height: np.ndarray  # (N,) m
    command: np.ndarray  # (N, 3) the command tracked during the step
    joint_pos: np.ndarray  # (N, 12) rad
    joint_vel: np.ndarray  # (N, 12) rad/s
    prev_joint_vel: np.ndarray  # (N, 12) rad/s, before the step
    torque: np.ndarray  # (N, 12) Nm, actuator forces at the last substep
    action: np.ndarray  # (N, 12) clipped action of the step
    prev_action: np.ndarray  # (N, 12) clipped action of the step before
    first_contact: np.ndarray  # (N, 4) bool: a foot touched down in this step
    air_time: np.ndarray  # (N, 4) s: flight time of each foot up to this step
    fell: np.ndarray  # (N,) bool: terminated by a fall
    stand_joints: np.ndarray  # (12,) rad
    soft_lo: np.ndarray  # (12,) rad
    soft_hi: np.ndarray  # (12,) rad
    dt: float  # s, control step


def track_lin_vel_xy_exp(s: StepState, r: RewardSpec) -> np.ndarray:
    """exp(-|cmd_xy - v_xy|^2 / sigma), base frame (legged_gym tracking_lin_vel)."""
    err = np.square(s.command[:, :2] - s.lin_vel[:, :2]).sum(axis=1)
    return np.exp(-err / r.tracking_sigma)


def track_ang_vel_z_exp(s: StepState, r: RewardSpec) -> np.ndarray:
    """exp(-(cmd_wz - w_z)^2 / sigma) (legged_gym tracking_ang_vel)."""
    return np.exp(-np.square(s.command[:, 2] - s.ang_vel[:, 2]) / r.tracking_sigma)


def lin_vel_z_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """Vertical base speed squared."""
    return np.square(s.lin_vel[:, 2])


def ang_vel_xy_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """Roll and pitch rates squared."""
    return np.square(s.ang_vel[:, :2]).sum(axis=1)


def flat_orientation_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """Horizontal components of the projected gravity squared (0 when level)."""
    return np.square(s.gravity[:, :2]).sum(axis=1)


def base_height_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """(base height - target)^2 on flat ground."""
    return np.square(s.base_height - r.base_height_target)


def joint_torques_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """Sum of squared joint torques."""
    return np.square(s.torque).sum(axis=1)


def joint_acc_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """Sum of squared joint accelerations over the control step."""
    return np.square((s.joint_vel - s.prev_joint_vel) / s.dt).sum(axis=1)


def action_rate_l2(s: StepState, r: RewardSpec) -> np.ndarray:
    """Sum of squared action changes."""
    return np.square(s.action - s.prev_action).sum(axis=1)


def joint_pos_limits(s: StepState, r: RewardSpec) -> np.ndarray:
    """How far the joints are beyond the soft limits (rad, summed)."""
    below = np.clip(s.soft_lo - s.joint_pos, 0.0, None)
    above = np.clip(s.joint_pos - s.soft_hi, 0.0, None)
    return (below + above).sum(axis=1)


def feet_air_time(s: StepState, r: RewardSpec) -> np.ndarray:
    """Sum over touch-downs of (flight time - threshold), only under a moving command (legged_gym)."""
    reward = ((s.air_time - r.air_time_threshold) * s.first_contact).sum(axis=1)
    return reward * (np.hypot(s.command[:, 0], s.command[:, 1]) > 0.1)


def stand_still(s: StepState, r: RewardSpec) -> np.ndarray:
    """Joint deviation from the standing angles under a zero (vx, vy) command."""
    dev = np.abs(s.joint_pos - s.stand_joints).sum(axis=1)
    return dev * (np.hypot(s.command[:, 0], s.command[:, 1]) < 0.1)


def termination(s: StepState, r: RewardSpec) -> np.ndarray:
    """1 where the episode ended by a fall (not a timeout)."""
    return s.fell.astype(np.float64)


RewardFn = Callable[[StepState, RewardSpec], np.ndarray]
REWARDS: dict[str, RewardFn] = {
    fn.__name__: fn
    for fn in (
        track_lin_vel_xy_exp,
        track_ang_vel_z_exp,
        lin_vel_z_l2,
        ang_vel_xy_l2,
        flat_orientation_l2,
        base_height_l2,
        joint_torques_l2,
        joint_acc_l2,
        action_rate_l2,
        joint_pos_limits,
        feet_air_time,
        stand_still,
        termination,
    )
}
assert tuple(REWARDS) == REWARD_TERMS, "caiman.spec.lowlevel.REWARD_TERMS must list the env's reward terms"


def _ops(x):
    """(einsum, row norm, empty(*shape) like x) of x's array library. The policy interface below takes
    numpy arrays (the C backend, the LL trainer) or torch tensors on any device (the warp backend);
    numpy's ops are the ones these functions always ran, and torch is imported only for tensors."""
    if isinstance(x, np.ndarray):
        return np.einsum, lambda a: np.linalg.norm(a, axis=1, keepdims=True), lambda *shape: np.empty(shape)
    torch = _torch()
    return torch.einsum, lambda a: torch.linalg.vector_norm(a, dim=1, keepdim=True), x.new_empty


def _torch():
    import torch  # only for tensor inputs: the numpy callers never load it here

    return torch


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices (body to world) of (N, 4) quaternions (w, x, y, z), normalised."""
    _, norm, empty = _ops(q)
    q = q / norm(q)
    w, x, y, z = q.T
    m = empty(len(q), 3, 3)
    m[:, 0, 0] = 1 - 2 * (y * y + z * z)
    m[:, 0, 1] = 2 * (x * y - w * z)
    m[:, 0, 2] = 2 * (x * z + w * y)
    m[:, 1, 0] = 2 * (x * y + w * z)
    m[:, 1, 1] = 1 - 2 * (x * x + z * z)
    m[:, 1, 2] = 2 * (y * z - w * x)
    m[:, 2, 0] = 2 * (x * z - w * y)
    m[:, 2, 1] = 2 * (y * z + w * x)
    m[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return m


# --------------------------------------------------------------------------- policy interface
# Pure functions of the Go2's state: the env below and the HL's Go2 low level
# (caiman.sim.lowlevel.go2) both build the policy's observation, its joint targets and the fall test
# with them, so a policy trained here sees the same inputs when it runs under the HL.


def nominal_targets(control: ControlSpec, model: mujoco.MjModel) -> np.ndarray:
    """(12,) PD targets of a zero action: go2.holding_ctrl of the standalone `model` ('holding') or the
    bare standing angles ('standing')."""
    return go2.holding_ctrl(model) if control.nominal == "holding" else go2.standing_joints()


def zero_nonfinite(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(actions with every row that holds a NaN or inf set to 0, (N,) bool: the rows that were finite)."""
    xp = np if isinstance(actions, np.ndarray) else _torch()
    finite = xp.isfinite(actions).all(axis=1)
    if not finite.all():
        actions = xp.where(finite[:, None], actions, 0.0)  # such an env holds its nominal pose
    return actions, finite


def joint_targets(
    actions: np.ndarray, nominal: np.ndarray, control: ControlSpec
) -> tuple[np.ndarray, np.ndarray]:
    """(clipped actions, PD targets nominal + action_scale * clipped), (N, 12) each; MuJoCo clamps the
    targets to the actuators' ctrlrange."""
    clip = control.action_clip
    a = actions.clip(-clip, clip)  # np.clip's method form, which torch tensors have too
    return a, nominal + control.action_scale * a


def policy_observation(
    qpos: np.ndarray,
    qvel: np.ndarray,
    command: np.ndarray,
    action: np.ndarray,
    stand_joints: np.ndarray,
    rot: np.ndarray | None = None,
) -> np.ndarray:
    """The clean (N, 48) policy observation (OBS_LAYOUT, no noise) of Go2 states.

    qpos (N, 19) and qvel (N, 18) are the robot's own (free joint, then the joints in go2.JOINT_NAMES
    order), command (N, 3) the (vx, vy, wz) to track in the base frame, action (N, 12) the previous
    clipped action; rot (N, 3, 3) the base's rotation if the caller has it (quat_to_matrix of qpos).
    """
    einsum, _, empty = _ops(qpos)
    if rot is None:
        rot = quat_to_matrix(qpos[:, 3:7])
    clean = empty(len(qpos), POLICY_DIM)
    clean[:, OBS_LAYOUT["base_lin_vel"]] = einsum("nji,nj->ni", rot, qvel[:, 0:3])
    clean[:, OBS_LAYOUT["base_ang_vel"]] = qvel[:, 3:6]
    clean[:, OBS_LAYOUT["projected_gravity"]] = -rot[:, 2, :]
    clean[:, OBS_LAYOUT["command"]] = command
    clean[:, OBS_LAYOUT["joint_pos"]] = qpos[:, 7:19] - stand_joints
    clean[:, OBS_LAYOUT["joint_vel"]] = qvel[:, 6:18]
    clean[:, OBS_LAYOUT["prev_action"]] = action
    return clean


def falls(t: TerminationSpec, rot: np.ndarray, height: np.ndarray, trunk: np.ndarray) -> np.ndarray:
    """(N,) bool: the robots that fell by the spec's termination terms, from the base rotation (N, 3, 3),
    the base height (N,) and whether the trunk touched the ground (N,) bool."""
    fell = trunk | False if t.trunk_contact else trunk & False  # a new array (numpy or torch)
    if t.max_tilt is not None:
        fell = fell | (rot[:, 2, 2] < np.cos(t.max_tilt))
    if t.min_base_height is not None:
        fell = fell | (height < t.min_base_height)
    return fell
