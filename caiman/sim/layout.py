"""Named column layouts of the HL env's arrays: s_h ("state") and the policy observation (Table I).

Code that reads a field reads it by name (`state[:, STATE.object_xy]`), never by position, so the
layouts are written down once, here. Every entry is a slice, or an int for a single column; the
order is the paper's (Table I for the policy) and must not change: checkpoints and trained policies
depend on it. caiman.sim.env builds the arrays in this order and tests/test_sim_env.py checks each
named field against the simulator's own state.
"""

from __future__ import annotations


class StateLayout:
    """s_h, (N, 12), world frame: robot pose, object pose, robot velocity, object velocity."""

    robot_pose = slice(0, 3)  # x, y, yaw
    robot_xy = slice(0, 2)
    robot_yaw = 2
    object_pose = slice(3, 6)
    object_xy = slice(3, 5)
    object_yaw = 5
    robot_velocity = slice(6, 9)  # vx, vy, wz: the achieved command in the world frame
    object_velocity = slice(9, 12)
    velocities = slice(6, 12)  # both
    width = 12


class PolicyLayout:
    """The "policy" (and "critic") observation, (N, 17 + 3 * walls), world frame (Table I order)."""

    robot_lin_vel = slice(0, 3)
    robot_ang_vel = slice(3, 6)
    robot_pose = slice(6, 9)
    robot_xy = slice(6, 8)
    robot_yaw = 8
    object_pose = slice(9, 12)
    object_xy = slice(9, 11)
    target = slice(12, 14)
    prev_command = slice(14, 17)  # the previous clipped command (vx, vy, wz)
    walls_start = 17  # then (x, y, yaw) per wall
    wall_width = 3

    def width(self, walls: int) -> int:
        return self.walls_start + self.wall_width * walls


STATE = StateLayout()
POLICY = PolicyLayout()
