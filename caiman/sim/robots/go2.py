"""Unitree Go2 in MJCF, from published parameters, with PD position servos on its 12 joints.

Geometry, masses, joint ranges and torque limits follow mujoco_menagerie's `unitree_go2` (see
the design notes); the centres of mass and principal moments of inertia are the published
ones, each link's principal axes taken as aligned with its body frame. Collision geometry is
primitive: four foot spheres (r 0.022, condim 3, ground only) and the trunk box (ground and
pushing); hips and legs are visual only. The base body is named "robot", like the planar robot's,
so scene sensors on body "robot" see the trunk.

Joint order (qpos[7:], qvel[6:], ctrl): legs FR, FL, RR, RL, each (hip, thigh, calf), as in
Unitree's SDK. Hip (abduction) turns about x, thigh and calf about y.

PD: `position` actuators, kp 25 Nm/rad and kv 0.5 Nms/rad on every joint, Isaac Lab's
UNITREE_GO2_CFG (the paper trained its LL in Isaac Sim); Unitree's unitree_rl_gym uses kp 20, kv
0.5 (action scale 0.25, dt 0.005, decimation 4), mjlab kp ~16 (hip, thigh) / ~36 (knee) at damping
ratio 2 over the armature. Armature is the rotor inertia reflected through the gearbox (1.11842e-4
kg m^2 times 6^2 hip and thigh, 9^2 knee; mjlab, from Unitree's URDF). At these gains the standing
angles as PD targets do not hold the robot: the knees and hips sag under its weight and the rear
sits down (base z ~0.16 m, pitch ~0.47 rad at kp 25; at kp 20 ~0.14 m). `holding_ctrl` gives the
targets that hold the pose; a policy's actions are offsets from the standing angles anyway. With
rigid feet the standing pose puts the base at 0.2868 m (`standing_height`); menagerie's keyframe
0.27 m would start the feet 17 mm deep. At kp 20 even the holding targets buckle (the robot tips
over after ~14 s); kp 25 holds (30 s checked), a narrow margin.

Solver: Newton, implicitfast, 200 Hz physics (4 steps per 50 Hz control step). Measured with one
thread on a 2-core machine shared with two training jobs (so upper bounds on cost): standing
(holding_ctrl, 20 s) and random targets (holding_ctrl + N(0, 0.3) rad, new every 0.02 s):

    setting                        stand steps/s  random steps/s  z drift 5-20 s  max roll/pitch
    dt 0.005 pyramidal it 10/20    87k            70k             0.09 mm         0.005 rad
    dt 0.005 pyramidal it 4/8      86k            67k             0.09 mm         0.005 rad
    dt 0.005 elliptic impratio 1   87k            37k             0.13 mm         0.005 rad
    dt 0.004 pyramidal it 10/20    79k            72k             0.08 mm         0.004 rad
    dt 0.010 pyramidal it 10/20    87k            74k             0.13 mm         0.010 rad

Newton converges in 1-3 iterations here, so the iteration caps cost nothing; the elliptic cone
halves throughput under motion. Kept (SOLVER): dt 0.005, pyramidal, impratio 1, 10/20 iterations,
mjlab's and legged_gym's rate; dt 0.01 stands as well but leaves little margin for foot impacts.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from caiman.sim.mjcf import GRAVITY, GROUND_BITS, PUSH_BITS, RobotParts, v

LEGS = ("FR", "FL", "RR", "RL")
PARTS = ("hip", "thigh", "calf")
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in PARTS)
ACTUATOR_NAMES = tuple(f"{leg}_{part}" for leg in LEGS for part in PARTS)
FOOT_GEOMS = tuple(f"{leg}_foot" for leg in LEGS)
BASE_BODY = "robot"
TRUNK_GEOM = "trunk"
FLOOR = "floor"
FOOT_SENSORS = tuple(f"{f}_ground" for f in FOOT_GEOMS)
TRUNK_SENSOR = "trunk_ground"

# Published parameters (mujoco_menagerie unitree_go2).
BASE_MASS = 6.921
HIP_MASS, THIGH_MASS, CALF_MASS = 0.678, 1.152, 0.241352
HIP_OFFSET = (0.1934, 0.0465, 0.0)  # base -> hip joint, front-left signs
THIGH_OFFSET = 0.0955  # hip -> thigh joint, lateral
THIGH_LENGTH = CALF_LENGTH = 0.213
FOOT_RADIUS = 0.022
TRUNK_HALF = (0.1881, 0.04675, 0.057)
HIP_RANGE = (-1.0472, 1.0472)
FRONT_THIGH_RANGE = (-1.5708, 3.4907)
REAR_THIGH_RANGE = (-0.5236, 4.5379)
CALF_RANGE = (-2.7227, -0.83776)
HIP_TORQUE, KNEE_TORQUE = 23.7, 45.43  # Nm; hip and thigh motors alike, the knee's geared 1.5x more
ROTOR_INERTIA = 1.11842e-4  # kg m^2
HIP_GEAR, KNEE_GEAR = 6.0, 9.0

STAND_JOINTS = (0.0, 0.9, -1.8)  # hip, thigh, calf of every leg

KP = 25.0  # Nm/rad
KD = 0.5  # Nms/rad
CONTROL_DT = 0.02  # s, 50 Hz policy


@dataclass(frozen=True)
class SolverSettings:
    """MuJoCo <option> values for the Go2."""

    timestep: float = 0.005
    cone: str = "pyramidal"
    impratio: float = 1.0
    iterations: int = 10
    ls_iterations: int = 20
    integrator: str = "implicitfast"

    def option_xml(self) -> str:
        return (
            f'<option timestep="{self.timestep:.6g}" integrator="{self.integrator}" cone="{self.cone}" '
            f'impratio="{self.impratio:.6g}" iterations="{self.iterations}" '
            f'ls_iterations="{self.ls_iterations}" gravity="0 0 {-GRAVITY}"/>'
        )


SOLVER = SolverSettings()
PHYSICS_DT = SOLVER.timestep


def joint_ranges() -> np.ndarray:
    """(12, 2) joint ranges (rad) in JOINT_NAMES order."""
    rows = []
    for leg in LEGS:
        thigh = FRONT_THIGH_RANGE if leg[0] == "F" else REAR_THIGH_RANGE
        rows += [HIP_RANGE, thigh, CALF_RANGE]
    return np.array(rows)


def torque_limits() -> np.ndarray:
    """(12,) actuator torque limits (Nm) in JOINT_NAMES order."""
    return np.array([HIP_TORQUE, HIP_TORQUE, KNEE_TORQUE] * len(LEGS))


def armature() -> np.ndarray:
    """(12,) joint armature (kg m^2): rotor inertia reflected through the gearbox."""
    return ROTOR_INERTIA * np.array([HIP_GEAR**2, HIP_GEAR**2, KNEE_GEAR**2] * len(LEGS))


def standing_joints() -> np.ndarray:
    """(12,) the standing joint angles (holding_ctrl gives the PD targets that keep them)."""
    return np.tile(STAND_JOINTS, len(LEGS))


def standing_height(joints: tuple[float, float, float] = STAND_JOINTS) -> float:
    """Base height (m) at which the feet of a leg at these (hip, thigh, calf) angles touch the ground."""
    _, thigh, calf = joints
    return float(THIGH_LENGTH * np.cos(thigh) + CALF_LENGTH * np.cos(thigh + calf) + FOOT_RADIUS)


def standing_qpos(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, z: float | None = None) -> np.ndarray:
    """(19,) free-joint pose (x, y, z, quat wxyz) and standing joint angles."""
    quat = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    z = standing_height() if z is None else z
    return np.concatenate([[x, y, z], quat, standing_joints()])


def holding_ctrl(model: mujoco.MjModel) -> np.ndarray:
    """(12,) PD targets that hold the standing pose under the robot's weight (no sag).

    Static balance in the standing pose of a standalone model: the weight is split between the front
    and rear feet by the centre of mass (left and right alike, vertical forces only); the joint
    torques that carry it, divided by each servo's kp, are added to the standing angles.
    """
    data = mujoco.MjData(model)
    data.qpos[:] = standing_qpos()
    mujoco.mj_forward(model, data)
    base = model.body(BASE_BODY).id
    weight = model.body_subtreemass[base] * GRAVITY
    feet = np.array([data.site_xpos[model.site(f).id] for f in FOOT_GEOMS])
    front, rear = feet[0, 0], feet[2, 0]
    share_front = (data.subtree_com[base, 0] - rear) / (front - rear)
    forces = 0.5 * weight * np.array([share_front, share_front, 1 - share_front, 1 - share_front])
    tau = data.qfrc_bias.copy()  # gravity only: the robot is at rest
    jac = np.zeros((3, model.nv))
    for foot, fz in zip(FOOT_GEOMS, forces, strict=True):
        mujoco.mj_jacSite(model, data, jac, None, model.site(foot).id)
        tau -= jac[2] * fz
    kp = model.actuator_gainprm[:, 0]
    return standing_joints() + tau[6:] / kp


def _leg(leg: str) -> str:
    sx = 1.0 if leg[0] == "F" else -1.0
    sy = 1.0 if leg[1] == "L" else -1.0
    lo, hi = joint_ranges()[LEGS.index(leg) * 3 + 1]
    arm_hip, _, arm_knee = armature()[:3]
    vis = 'contype="0" conaffinity="0" group="1"'
    return f"""
      <body name="{leg}_hip" pos="{v(sx * HIP_OFFSET[0], sy * HIP_OFFSET[1], HIP_OFFSET[2])}">
        <inertial pos="{v(-sx * 0.0054, sy * 0.00194, -0.000105)}" mass="{HIP_MASS}"
                  diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="{leg}_hip_joint" axis="1 0 0" range="{v(*HIP_RANGE)}" armature="{arm_hip:.6g}"/>
        <geom type="cylinder" size="0.046 0.02" pos="{v(0, sy * 0.08, 0)}" euler="1.5708 0 0"
              rgba="0.6 0.62 0.66 1" {vis}/>
        <body name="{leg}_thigh" pos="{v(0, sy * THIGH_OFFSET, 0)}">
          <inertial pos="{v(-0.00374, -sy * 0.0223, -0.0327)}" mass="{THIGH_MASS}"
                    diaginertia="0.00595 0.00584 0.000879"/>
          <joint name="{leg}_thigh_joint" axis="0 1 0" range="{v(lo, hi)}" armature="{arm_hip:.6g}"/>
          <geom type="capsule" fromto="{v(0, 0, 0, 0, 0, -THIGH_LENGTH)}" size="0.02"
                rgba="0.6 0.62 0.66 1" {vis}/>
          <body name="{leg}_calf" pos="{v(0, 0, -THIGH_LENGTH)}">
            <inertial pos="{v(0.0063, -sy * 0.00062, -0.1414)}" mass="{CALF_MASS}"
                      diaginertia="0.00146 0.00149 5.31e-05"/>
            <joint name="{leg}_calf_joint" axis="0 1 0" range="{v(*CALF_RANGE)}" armature="{arm_knee:.6g}"/>
            <geom type="capsule" fromto="{v(0, 0, 0, 0, 0, -CALF_LENGTH + FOOT_RADIUS)}" size="0.012"
                  rgba="0.15 0.15 0.17 1" {vis}/>
            <geom name="{leg}_foot" type="sphere" size="{FOOT_RADIUS}" pos="{v(0, 0, -CALF_LENGTH)}"
                  contype="0" conaffinity="{GROUND_BITS}" condim="3" friction="1 0.005 0.0001"
                  rgba="0.1 0.1 0.1 1"/>
            <site name="{leg}_foot" pos="{v(0, 0, -CALF_LENGTH)}" size="0.01"/>
          </body>
        </body>
      </body>"""


def go2_body(x: float = 0.0, y: float = 0.0, z: float | None = None) -> str:
    """The worldbody fragment of the Go2: a free base named BASE_BODY and four legs."""
    z = standing_height() if z is None else z
    legs = "".join(_leg(leg) for leg in LEGS)
    # The trunk touches the ground (falls) and pushable things, but never the feet.
    return f"""
    <body name="{BASE_BODY}" pos="{v(x, y, z)}">
      <freejoint name="robot_root"/>
      <inertial pos="0.021112 0 -0.005366" mass="{BASE_MASS}" diaginertia="0.0245 0.0981 0.107"/>
      <geom name="{TRUNK_GEOM}" type="box" size="{v(*TRUNK_HALF)}" rgba="0.22 0.26 0.32 1"
            contype="{PUSH_BITS}" conaffinity="{GROUND_BITS | PUSH_BITS}" condim="3" friction="0.5 0.005 0.0001"/>
      <geom type="box" size="0.04 0.045 0.04" pos="0.23 0 0.01" rgba="0.2 0.75 0.95 1"
            contype="0" conaffinity="0" group="1"/>
      <site name="imu" pos="-0.02557 0 0.04232" size="0.01"/>{legs}
    </body>"""


def go2_actuators(kp: float = KP, kd: float = KD) -> str:
    """The <actuator> children: one PD position servo per joint, ctrl clamped to the joint range."""
    lines = []
    for name, joint, (lo, hi), tau in zip(
        ACTUATOR_NAMES, JOINT_NAMES, joint_ranges(), torque_limits(), strict=True
    ):
        lines.append(
            f'<position name="{name}" joint="{joint}" kp="{kp:.6g}" kv="{kd:.6g}" '
            f'ctrlrange="{v(lo, hi)}" forcerange="{v(-tau, tau)}"/>'
        )
    return "\n    ".join(lines)


def go2_mjcf(solver: SolverSettings = SOLVER, kp: float = KP, kd: float = KD) -> str:
    """A standalone MJCF: the Go2 standing on a friction-1 ground plane (keyframe ctrl: the bare angles)."""
    return f"""<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  {solver.option_xml()}
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0.3 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" rgba="0.55 0.6 0.65 1" friction="1 0.005 0.0001"
          contype="{GROUND_BITS}" conaffinity="{GROUND_BITS}"/>
    {go2_body()}
  </worldbody>
  <actuator>
    {go2_actuators(kp, kd)}
  </actuator>
  <keyframe>
    <key name="stand" qpos="{v(*standing_qpos())}" ctrl="{v(*standing_joints())}"/>
  </keyframe>
</mujoco>
"""


def go2_model(solver: SolverSettings = SOLVER, kp: float = KP, kd: float = KD) -> mujoco.MjModel:
    """The compiled standalone Go2 model; its keyframe "stand" holds the pose (holding_ctrl)."""
    model = mujoco.MjModel.from_xml_string(go2_mjcf(solver, kp, kd))
    model.key_ctrl[0] = holding_ctrl(model)
    return model


def ground_contact_sensors(floor: str = FLOOR) -> list[str]:
    """The <sensor> children the low level reads: each foot's and the trunk's contact with the floor
    geom (FOOT_SENSORS, TRUNK_SENSOR); the LL env's standalone model and the HL scene
    (caiman.sim.scene) both carry them for the Go2."""
    sensors = [
        f'<contact name="{s}" geom1="{g}" geom2="{floor}" data="found" num="1"/>'
        for s, g in zip(FOOT_SENSORS, FOOT_GEOMS, strict=True)
    ]
    sensors.append(
        f'<contact name="{TRUNK_SENSOR}" geom1="{TRUNK_GEOM}" geom2="{floor}" data="found" num="1"/>'
    )
    return sensors


def scene_parts(*extra_sensors: str) -> RobotParts:
    """The Go2 in a task's world: SOLVER's <option> (200 Hz, the rate its low level is trained at), its
    body (free base "robot" standing at the origin, 12 PD joints), actuators, and as sensors the
    `extra_sensors` and each foot's and the trunk's floor contact (the low level's fall test reads the
    trunk's)."""
    sensors = [*extra_sensors, *ground_contact_sensors(FLOOR)]
    return RobotParts(SOLVER.option_xml(), go2_body(), go2_actuators(), "\n    ".join(sensors))
