"""The planar base: a Go2-sized box on slide-x, slide-y and hinge-yaw joints, driven by velocity servos.

Its qpos is the world pose (x, y, yaw); it does not touch the floor (contype/conaffinity), only the
object and the walls. The three actuators `cmd_vx`, `cmd_vy`, `cmd_wz` act on site `robot_base` in
the base's own frame with gains kv and force limits, so one HL command is one ctrl write and the
servos track it inside MuJoCo; their force sensors are the push force the planar scene reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from caiman.sim.mjcf import GRAVITY, PUSH_BITS, RobotParts, box_inertia, planar_joints, v
from caiman.spec import CommandLimits

JOINTS = ("robot_x", "robot_y", "robot_yaw")
COMMAND_ACTUATORS = ("cmd_vx", "cmd_vy", "cmd_wz")
SENSOR_PUSH_FORCE = ("robot_force_x", "robot_force_y", "robot_torque_z")  # the base's servo forces


@dataclass(frozen=True)
class RobotGeometry:
    """The planar base: a Go2-sized box with velocity actuators in its own frame."""

    size: tuple[float, float, float] = (0.70, 0.31, 0.30)  # length, width, height (m)
    mass: float = 15.0  # kg
    z_bottom: float = 0.02  # m, gap under the box (no floor contact anyway)
    kv_xy: float = 300.0  # N/(m/s)
    kv_yaw: float = 50.0  # Nm/(rad/s)
    force_limit: float = 150.0  # N
    torque_limit: float = 50.0  # Nm

    @property
    def radius(self) -> float:
        """Half diagonal of the footprint (m): a circle that contains the robot."""
        return 0.5 * math.hypot(self.size[0], self.size[1])


ROBOT = RobotGeometry()


def body() -> str:
    """The base's <body> "robot" (a box with a head and a stripe to show its heading)."""
    lx, ly, lz = ROBOT.size
    zc = ROBOT.z_bottom + lz / 2
    return f"""
    <body name="robot" pos="0 0 {zc:.6g}">
      {planar_joints("robot")}
      <inertial pos="0 0 0" mass="{ROBOT.mass:.6g}" diaginertia="{box_inertia(ROBOT.mass, lx, ly, lz)}"/>
      <geom name="robot_box" type="box" size="{v(lx / 2, ly / 2, lz / 2)}" material="robot"
            contype="{PUSH_BITS}" conaffinity="{PUSH_BITS}" friction="0.5 0.005 0.0001"/>
      <geom name="robot_head" type="box" size="{v(0.04, ly / 2 - 0.03, 0.05)}"
            pos="{v(lx / 2 - 0.045, 0, lz / 2 - 0.045)}" material="robot_head" contype="0" conaffinity="0" mass="0"/>
      <geom name="robot_stripe" type="box" size="{v(lx / 2 - 0.12, 0.03, 0.004)}"
            pos="{v(-0.06, 0, lz / 2)}" material="robot_head" contype="0" conaffinity="0" mass="0"/>
      <site name="robot_base" pos="0 0 0" size="0.02"/>
    </body>"""


def scene_parts(limits: CommandLimits, timestep: float, islands: bool = True) -> RobotParts:
    """The <option> (`timestep`, implicitfast; constraint islands off if not `islands`), the body, the
    velocity servos (ctrl ranges the command `limits`) and their force sensors."""
    r = ROBOT
    option = f'<option timestep="{timestep:.6g}" integrator="implicitfast" gravity="0 0 {-GRAVITY}"/>'
    if not islands:
        option = option[:-2] + '>\n    <flag island="disable"/>\n  </option>'
    actuators = f"""<velocity name="cmd_vx" site="robot_base" gear="1 0 0 0 0 0" kv="{r.kv_xy:.6g}"
              ctrlrange="{v(-limits.vx, limits.vx)}" forcerange="{v(-r.force_limit, r.force_limit)}"/>
    <velocity name="cmd_vy" site="robot_base" gear="0 1 0 0 0 0" kv="{r.kv_xy:.6g}"
              ctrlrange="{v(-limits.vy, limits.vy)}" forcerange="{v(-r.force_limit, r.force_limit)}"/>
    <velocity name="cmd_wz" site="robot_base" gear="0 0 0 0 0 1" kv="{r.kv_yaw:.6g}"
              ctrlrange="{v(-limits.wz, limits.wz)}" forcerange="{v(-r.torque_limit, r.torque_limit)}"/>"""
    sensors = "\n    ".join(
        f'<actuatorfrc name="{n}" actuator="{a}"/>'
        for n, a in zip(SENSOR_PUSH_FORCE, COMMAND_ACTUATORS, strict=True)
    )
    return RobotParts(option, body(), actuators, sensors)
