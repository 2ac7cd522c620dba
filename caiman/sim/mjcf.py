"""MJCF pieces that the scene (caiman.sim.scene) and the robots (caiman.sim.robots) share.

A module of its own so that neither of the two imports the other for them.
"""

from __future__ import annotations

from typing import NamedTuple

GRAVITY = 9.81

# Collision classes: bit 0 (1) is the ground, bit 1 (2) is pushing (robot, object, walls).
GROUND_BITS = 1
PUSH_BITS = 2


class RobotParts(NamedTuple):
    """What a robot adds to a task's world: the scene's <option>, its body, actuators and extra sensors."""

    option: str
    body: str
    actuators: str
    sensors: str


def v(*xs: float) -> str:
    """Numbers as an MJCF vector attribute (6 significant digits)."""
    return " ".join(f"{x:.6g}" for x in xs)


def box_inertia(mass: float, sx: float, sy: float, sz: float) -> str:
    """The diagonal inertia of a solid box of full sizes sx, sy, sz, as an MJCF attribute."""
    ixx = mass * (sy**2 + sz**2) / 12
    iyy = mass * (sx**2 + sz**2) / 12
    izz = mass * (sx**2 + sy**2) / 12
    return f"{ixx:.6g} {iyy:.6g} {izz:.6g}"


def planar_joints(
    prefix: str, frictionloss: tuple[float, float, float] | None = None, digits: int = 6
) -> str:
    """Slide-x, slide-y and hinge-yaw joints `<prefix>_x`, `_y`, `_yaw`: a body moving in the plane."""
    fl = frictionloss or (0.0, 0.0, 0.0)
    g = f".{digits}g"
    return (
        f'<joint name="{prefix}_x" type="slide" axis="1 0 0" frictionloss="{fl[0]:{g}}"/>\n'
        f'<joint name="{prefix}_y" type="slide" axis="0 1 0" frictionloss="{fl[1]:{g}}"/>\n'
        f'<joint name="{prefix}_yaw" type="hinge" axis="0 0 1" frictionloss="{fl[2]:{g}}"/>\n'
    )
