"""TaskSpec -> MJCF: ground, robot (planar base or Go2), planar object (box or cart), walls, target.

Everything moves in the plane. Robot and object each have slide-x, slide-y and hinge-yaw joints
on a body whose x and y are 0, so qpos is the world pose (x, y, yaw). Neither touches the floor
(contype/conaffinity): a free-jointed box pushed on a plane rocks and hops in MuJoCo, while a
planar body with its ground friction modelled explicitly stays flat by construction.

Ground friction of the box (ObjectSpec.ground_friction), Coulomb mu*m*g whatever the mass:
- isotropic (default): k = FRICTION_DIRECTIONS = 6 frictionloss rows w = mu*m*g*pi/(2k), one per
  direction a = 0, 30, ..., 150 deg: on the x and y slide joints and on fixed tendons x cos a + y sin a.
  Rows in parallel add up to a regular 12-gon that resists a slide at any heading with mu*m*g on
  average, within 1/cos(15 deg) (3.5 %) of it. Measured (single_object, mu 0.4, 5.5 kg, dt 0.01 s): a
  box launched at 2 m/s travels 0.969-1.004 v^2/(2 mu g) at every heading (0.5 deg grid; spread 3.6 %)
  and turns by at most 3.9 deg; pushed straight by the planar robot at 0.5 m/s it goes within 3.1 deg
  of the push at every heading. The polygon's sides still bias a slide driven just past breakaway: a
  constant force 1.05 (1.3) mu*m*g moves it within 13.6 (11.0) deg of the force; the circle would
  be exact, the square is off by 36 deg at 1.3 mu*m*g. No dof beyond x, y, yaw: nothing to rock, hop
  or sink with. Constraint islands are off in this planar scene: with 7 friction rows always active,
  discovering them cost ~6 % and a robot and a box have nothing to split.
- axis_aligned: the model before ObjectSpec.ground_friction existed, to the byte of the MJCF:
  frictionloss mu*m*g on the x and y joints, a square, so a box sliding at 45 deg to the world axes
  meets sqrt(2) times the force and travels 0.70x as far as along an axis (0.69-0.98 v^2/(2 mu g)).
- yaw, both: frictionloss mu*m*g*r_eff on the hinge (r_eff: the footprint's mean distance from its
  centre, the lever arm of uniformly spread Coulomb friction), independent of sliding as before.
Options measured before choosing (raw batched physics of single_object, 256 envs, one thread, CPU
time, interleaved with axis_aligned; env HL steps/s in parentheses): this 12-gon -5 % (env -5 to -10 %);
a 16-gon (k = 8: spread 2.0 %, turn 2.9 deg, breakaway bias 9.8 deg) -11 % (env -12 %), over the
budget of ~10 %; the 12-gon with islands on -14 %. A floor contact (a slide-z dof, a sphere foot on
an explicit pair, torsional friction mu*r_eff) with elliptic cones is exactly isotropic with the
ellipsoidal limit surface, but costs -20 to -23 % and `cone` is scene-wide: the Go2 world must keep
its pyramidal cones (its LL policy is trained with them; caiman.sim.robots.go2 measures elliptic at half
the throughput), and a pyramidal contact is an L1 diamond (45 deg / 0 deg travel 1.42). Force-limited
dampers along k directions (the cart's scheme) need no constraint rows (-2 %) but implicitfast
integrates several of them on off-axis directions wrongly in MuJoCo 4.1.0 (k = 8: a slide at 45 deg
travels 1.20x as far as at 0 deg; 1.00x under implicit). The Go2 world uses the same rows.

Ground friction of the cart: Coulomb-like dampers on sites of the cart (velocity actuators with
ctrl 0, a high gain and a force range), in the cart's frame (a coast at 1 m/s along or across it
goes the same way at any yaw): at the rear axle (two fixed wheels) mu*N across the wheels and rho*N
along them; at the front axle (two casters) rho*N in both directions; a small yaw term for the rear
wheels turning in opposite directions. N is half the weight on each axle. ground_friction does not
apply to it.

robot: go2 swaps the planar base for caiman.sim.robots.go2's model (free base body "robot", 12 PD position
servos) in the same world. Its trunk is its only geom that touches the object and the walls (the
feet touch only the ground), so the robot-object contact sensor on body "robot" sees the pushes.
The scene runs at go2.PHYSICS_DT (0.005 s, the rate the LL policy is trained at) with go2.SOLVER's
options; TaskSpec.physics_dt (0.01 s in the tasks) is the planar base's timestep and is not used.
Sensors beyond the planar scene's two contacts: the net robot-object contact force (world frame; the
planar base's servo-force sensors have no Go2 counterpart) and the foot and trunk floor contacts of
the LL env (caiman.sim.robots.go2.ground_contact_sensors), whose trunk contact is its fall test.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from caiman.sim.mjcf import GRAVITY, GROUND_BITS, PUSH_BITS, RobotParts, box_inertia, planar_joints, v
from caiman.sim.robots import go2, planar
from caiman.spec import ObjectSpec, TaskSpec

# Isotropic box: the number k of equally spaced directions carrying its sliding friction (even, so that
# x and y are among them); the friction set is a regular 2k-gon. See "Ground friction" above.
FRICTION_DIRECTIONS = 6

CART_WHEEL_RADIUS = 0.06  # m
CART_AXLE_INSET = 0.08  # m, axle distance from the cart's front and rear faces
CART_V_EPS = 0.02  # m/s, speed at which a cart damper reaches its Coulomb limit
CART_W_EPS = 0.05  # rad/s, the same for yaw

# Names shared with the env and the low levels (the robots' own: caiman.sim.robots).
OBJECT_JOINTS = ("object_x", "object_y", "object_yaw")
CART_DAMPERS = ("cart_rear_lat", "cart_rear_roll", "cart_front_x", "cart_front_y", "cart_yaw")
OBJECT_FRICTION_TENDON = "object_slide"  # prefix of the isotropic box's friction tendons
SENSOR_ROBOT_OBJECT = "robot_object_contact"
SENSOR_OBJECT_WALL = "object_wall_contact"
SENSOR_ROBOT_OBJECT_FORCE = "robot_object_force"  # Go2: net robot-object contact force (world frame)


def footprint_lever_arm(length: float, width: float, n: int = 200) -> float:
    """Mean distance (m) of a uniform length x width rectangle from its centre."""
    xs = (np.arange(n) + 0.5) / n - 0.5
    gx, gy = np.meshgrid(xs * length, xs * width)
    return float(np.hypot(gx, gy).mean())


def pushing_half_length(task: TaskSpec) -> float:
    """How far ahead of the base the robot's pushing face lies (m): the planar box's front, or the
    Go2's trunk front (its only geom that touches the object)."""
    if task.robot == "go2":
        return go2.TRUNK_HALF[0]
    return 0.5 * planar.ROBOT.size[0]


def object_radius(obj: ObjectSpec) -> float:
    """Half diagonal of the object's footprint (m)."""
    return 0.5 * math.hypot(obj.size[0], obj.size[1])


def box_frictionloss(obj: ObjectSpec, mass: float, mu: float) -> tuple[float, float, float]:
    """Axis-aligned model: joint frictionloss (N, N, Nm) of a planar box of this mass and Coulomb coefficient."""
    f = mu * mass * GRAVITY
    return f, f, f * footprint_lever_arm(obj.size[0], obj.size[1])


def friction_directions() -> np.ndarray:
    """The isotropic box's FRICTION_DIRECTIONS friction directions (rad): equally spaced on [0, pi), 0 and
    pi/2 (the slide joints' axes) among them."""
    return np.pi * np.arange(FRICTION_DIRECTIONS) / FRICTION_DIRECTIONS


def friction_tendon_directions() -> np.ndarray:
    """The directions (rad) that the isotropic box's fixed tendons carry: all but the x and y axes, whose
    friction sits on the slide joints themselves."""
    d = friction_directions()
    return d[(d != 0) & (d != np.pi / 2)]


def box_friction(obj: ObjectSpec, mass, mu) -> tuple[np.ndarray, np.ndarray]:
    """The box's ground friction as MuJoCo frictionloss, for masses (kg) and coefficients that broadcast:
    on the dofs x, y, yaw (..., 3) (N, N, Nm) and on the friction tendons, in the order of
    friction_tendon_directions (..., k - 2) (N).

    isotropic: each of the k = FRICTION_DIRECTIONS directions carries w = mu m g pi / (2 k), so that the
    force resisting a slide at heading h, w * sum_i |cos(h - a_i)|, averages mu m g over headings and stays
    within a factor 1 / cos(pi / 2k) (3.5 % for k = 6) of it; axis_aligned: mu m g on x and y, no tendons.
    Yaw, either way: mu m g r_eff (footprint_lever_arm).
    """
    f = np.asarray(mu * mass * GRAVITY, dtype=float)
    torque = f * footprint_lever_arm(obj.size[0], obj.size[1])
    if obj.ground_friction == "axis_aligned":
        return np.stack([f, f, torque], axis=-1), np.zeros((*f.shape, 0))
    k = FRICTION_DIRECTIONS
    w = f * (np.pi / (2 * k))
    tendons = np.repeat(w[..., None], k - 2, axis=-1)
    return np.stack([w, w, torque], axis=-1), tendons


def cart_damper_limits(obj: ObjectSpec, mass: float, mu: float) -> np.ndarray:
    """Force limits (N, N, N, N, Nm) of the cart dampers, in the order of CART_DAMPERS."""
    axle_load = 0.5 * mass * GRAVITY
    rho = obj.rolling_friction
    half_track = 0.5 * obj.size[1] - 0.05
    return np.array(
        [mu * axle_load, rho * axle_load, rho * axle_load, rho * axle_load, rho * axle_load * half_track]
    )


def cart_damper_gains(limits: np.ndarray) -> np.ndarray:
    """Damper gains kv that reach each limit at CART_V_EPS (CART_W_EPS for yaw)."""
    eps = np.array([CART_V_EPS] * 4 + [CART_W_EPS])
    return limits / eps


def _box_object(obj: ObjectSpec) -> str:
    sx, sy, sz = obj.size
    if obj.ground_friction == "axis_aligned":  # the model before ObjectSpec.ground_friction, to the digit
        fl, digits = box_frictionloss(obj, obj.mass, obj.friction), 6
    else:
        fl, digits = tuple(box_friction(obj, obj.mass, obj.friction)[0]), 12
    return f"""
    <body name="object" pos="0 0 {sz / 2:.6g}">
      {planar_joints("object", fl, digits)}
      <inertial pos="0 0 0" mass="{obj.mass:.6g}" diaginertia="{box_inertia(obj.mass, sx, sy, sz)}"/>
      <geom name="object_box" type="box" size="{v(sx / 2, sy / 2, sz / 2)}" material="box"
            contype="{PUSH_BITS}" conaffinity="{PUSH_BITS}" friction="0.5 0.005 0.0001"/>
    </body>"""


def _cart_object(obj: ObjectSpec) -> str:
    sx, sy, sz = obj.size
    r = CART_WHEEL_RADIUS
    basket_h = sz - 2 * r
    x_axle = sx / 2 - CART_AXLE_INSET
    y_wheel = sy / 2 - 0.05
    wheels = []
    for side in (-1, 1):
        # rear: fixed wheels, axis across the cart
        wheels.append(
            f'<geom type="cylinder" size="{v(r, 0.025)}" pos="{v(-x_axle, side * y_wheel, r)}" '
            f'euler="1.5708 0 0" material="wheel" contype="0" conaffinity="0" mass="0"/>'
        )
        # front: casters, a smaller wheel under a swivel
        wheels.append(
            f'<geom type="cylinder" size="{v(0.7 * r, 0.02)}" pos="{v(x_axle, side * y_wheel, 0.7 * r)}" '
            f'euler="1.5708 0 0" material="wheel" contype="0" conaffinity="0" mass="0"/>'
        )
        wheels.append(
            f'<geom type="cylinder" size="{v(0.02, r / 2)}" pos="{v(x_axle, side * y_wheel, 1.5 * r)}" '
            f'material="metal" contype="0" conaffinity="0" mass="0"/>'
        )
    wheel_xml = "\n      ".join(wheels)
    return f"""
    <body name="object" pos="0 0 0">
      {planar_joints("object")}
      <inertial pos="0 0 {r + basket_h / 2 + r:.6g}" mass="{obj.mass:.6g}"
                diaginertia="{box_inertia(obj.mass, sx, sy, basket_h)}"/>
      <geom name="object_box" type="box" size="{v(sx / 2, sy / 2, basket_h / 2)}"
            pos="{v(0, 0, 2 * r + basket_h / 2)}" material="cart"
            contype="{PUSH_BITS}" conaffinity="{PUSH_BITS}" friction="0.5 0.005 0.0001"/>
      <geom type="box" size="{v(0.02, sy / 2, 0.02)}" pos="{v(-sx / 2 + 0.02, 0, 2 * r + basket_h + 0.02)}"
            material="metal" contype="0" conaffinity="0" mass="0"/>
      {wheel_xml}
      <site name="cart_rear_axle" pos="{v(-x_axle, 0, r)}" size="0.02"/>
      <site name="cart_front_axle" pos="{v(x_axle, 0, r)}" size="0.02"/>
      <site name="cart_centre" pos="0 0 {r:.6g}" size="0.02"/>
    </body>"""


def _isotropic_box(obj: ObjectSpec) -> bool:
    return obj.kind == "box" and obj.ground_friction == "isotropic"


def object_friction_tendons(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the isotropic box's friction tendons in a compiled scene (empty for the other models)."""
    prefix = OBJECT_FRICTION_TENDON + "_"
    return np.array(
        [i for i in range(model.ntendon) if model.tendon(i).name.startswith(prefix)], dtype=np.int64
    )


def _box_tendons(obj: ObjectSpec) -> str:
    """The isotropic box's fixed tendons (x cos a + y sin a) with frictionloss, one per tendon direction."""
    if not _isotropic_box(obj):
        return ""
    forces = box_friction(obj, obj.mass, obj.friction)[1]
    lines = []
    for a, f in zip(friction_tendon_directions(), forces, strict=True):
        lines.append(
            f'<fixed name="{OBJECT_FRICTION_TENDON}_{round(math.degrees(a) * 10):04d}" frictionloss="{f:.12g}">'
            f'<joint joint="object_x" coef="{math.cos(a):.15g}"/>'
            f'<joint joint="object_y" coef="{math.sin(a):.15g}"/></fixed>'
        )
    return "\n  <tendon>\n    " + "\n    ".join(lines) + "\n  </tendon>"


def _cart_actuators(obj: ObjectSpec) -> str:
    limits = cart_damper_limits(obj, obj.mass, obj.friction)
    gains = cart_damper_gains(limits)
    sites_gears = (
        ("cart_rear_axle", "0 1 0 0 0 0"),
        ("cart_rear_axle", "1 0 0 0 0 0"),
        ("cart_front_axle", "1 0 0 0 0 0"),
        ("cart_front_axle", "0 1 0 0 0 0"),
        ("cart_centre", "0 0 0 0 0 1"),
    )
    lines = []
    for name, (site, gear), f, kv in zip(CART_DAMPERS, sites_gears, limits, gains, strict=True):
        lines.append(
            f'<general name="{name}" site="{site}" gear="{gear}" gainprm="0" biastype="affine" '
            f'biasprm="0 0 {-kv:.6g}" ctrllimited="false" forcelimited="true" '
            f'forcerange="{v(-f, f)}"/>'
        )
    return "\n    ".join(lines)


def _walls(task: TaskSpec) -> str:
    out = []
    for i, w in enumerate(task.walls):
        out.append(
            f'<geom name="wall{i}" type="box" size="{v(w.length / 2, w.thickness / 2, w.height / 2)}" '
            f'pos="{v(w.x, w.y, w.height / 2)}" euler="0 0 {w.yaw:.6g}" material="wall" '
            f'contype="{PUSH_BITS}" conaffinity="{PUSH_BITS}" friction="0.5 0.005 0.0001"/>'
        )
    return "\n    ".join(out)


def _target_area(task: TaskSpec) -> str:
    if task.target.kind != "area":
        return ""
    (x0, x1), (y0, y1) = task.target.x, task.target.y
    return (
        f'<geom name="target_area" type="box" size="{v((x1 - x0) / 2, (y1 - y0) / 2, 0.002)}" '
        f'pos="{v((x0 + x1) / 2, (y0 + y1) / 2, 0.002)}" material="target_area" contype="0" conaffinity="0"/>'
    )


def target_points(task: TaskSpec) -> list[tuple[float, float]]:
    """Points whose bounding box holds every target the task can draw: the fixed target, or two
    opposite corners of the target area."""
    if task.target.kind == "fixed":
        return [tuple(task.target.xy)]
    return [(task.target.x[0], task.target.y[0]), (task.target.x[1], task.target.y[1])]


def scene_bounds(task: TaskSpec, margin: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners in the plane of the start ranges' centres, the walls and the target (area)."""
    pts = [
        (np.mean(task.robot_init.x), np.mean(task.robot_init.y)),
        (np.mean(task.object_init.x), np.mean(task.object_init.y)),
    ]
    pts += target_points(task)
    for w in task.walls:
        dx, dy = 0.5 * w.length * math.cos(w.yaw), 0.5 * w.length * math.sin(w.yaw)
        pts += [(w.x - dx, w.y - dy), (w.x + dx, w.y + dy)]
    p = np.asarray(pts, float)
    return p.min(axis=0) - margin, p.max(axis=0) + margin


def initial_target(task: TaskSpec) -> tuple[float, float]:
    """The target at build time: the fixed one, or the centre of the area."""
    if task.target.kind == "fixed":
        return task.target.xy
    return (float(np.mean(task.target.x)), float(np.mean(task.target.y)))


def robot_parts(task: TaskSpec) -> RobotParts:
    """The task's robot in its world: the planar base at TaskSpec.physics_dt (constraint islands off
    with the isotropic box's friction rows, which make them cost more than they save: see the
    docstring), or the Go2 at its own rate with the robot-object contact force as an extra sensor."""
    if task.robot == "planar":
        return planar.scene_parts(
            task.command_limits, task.physics_dt, islands=not _isotropic_box(task.object)
        )
    if task.robot == "go2":
        return go2.scene_parts(
            f'<contact name="{SENSOR_ROBOT_OBJECT_FORCE}" body1="robot" body2="object" '
            f'data="force" reduce="netforce" num="1"/>'
        )
    raise NotImplementedError(f"robot {task.robot!r} has no scene")


def build_mjcf(task: TaskSpec) -> str:
    """The MJCF of a task's scene with its robot: the planar base or the Go2 (task.robot).

    The world (ground, object, walls, target) and the contact sensors robot-object and object-wall
    are the same for both; the Go2 pushes with its trunk (its legs touch only the ground), and its
    scene runs at the Go2's physics timestep (go2.PHYSICS_DT) whatever TaskSpec.physics_dt says.
    """
    obj = task.object
    tx, ty = initial_target(task)
    object_xml = _box_object(obj) if obj.kind == "box" else _cart_object(obj)
    cart_xml = _cart_actuators(obj) if obj.kind == "cart" else ""
    option, robot_xml, robot_actuators, sensors = robot_parts(task)
    lo, hi = scene_bounds(task)
    centre, extent = 0.5 * (lo + hi), 0.5 * float(np.hypot(*(hi - lo))) + 0.5
    return f"""<mujoco model={quoteattr("caiman_" + task.name)}>
  <compiler angle="radian" autolimits="true"/>
  {option}
  <statistic center="{v(centre[0], centre[1], 0.25)}" extent="{extent:.6g}"/>
  <visual>
    <map shadowclip="2"/>
    <global offwidth="1600" offheight="1200" azimuth="-130" elevation="-45"/>
    <quality shadowsize="4096" offsamples="8"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.58 0.62 0.66" rgb2="0.5 0.54 0.58"
             width="256" height="256"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.9 0.93 0.97" rgb2="0.6 0.7 0.8"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.0"/>
    <material name="robot" rgba="0.22 0.26 0.32 1"/>
    <material name="robot_head" rgba="0.2 0.75 0.95 1"/>
    <material name="box" rgba="0.78 0.55 0.32 1"/>
    <material name="cart" rgba="0.25 0.5 0.8 1"/>
    <material name="wheel" rgba="0.08 0.08 0.08 1"/>
    <material name="metal" rgba="0.6 0.6 0.62 1"/>
    <material name="wall" rgba="0.86 0.84 0.8 1"/>
    <material name="target" rgba="1 0.85 0.05 0.9" emission="0.4"/>
    <material name="target_area" rgba="1 0.85 0.05 0.25"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 8" dir="0.3 0.5 -1" directional="true" castshadow="false"
           diffuse="0.55 0.55 0.55"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"
          contype="{GROUND_BITS}" conaffinity="{GROUND_BITS}"/>
    {_walls(task)}
    {_target_area(task)}
    {robot_xml}
    {object_xml}
    <body name="target" mocap="true" pos="{v(tx, ty, 0.12)}">
      <geom name="target_marker" type="sphere" size="0.12" material="target" contype="0" conaffinity="0"/>
    </body>
  </worldbody>{_box_tendons(obj)}
  <actuator>
    {robot_actuators}
    {cart_xml}
  </actuator>
  <sensor>
    <contact name="{SENSOR_ROBOT_OBJECT}" body1="robot" body2="object" data="found" num="1"/>
    <contact name="{SENSOR_OBJECT_WALL}" body1="object" body2="world" data="found" num="1"/>
    {sensors}
  </sensor>
</mujoco>
"""


def build_model(task: TaskSpec) -> mujoco.MjModel:
    """The compiled MjModel of a task's scene."""
    return mujoco.MjModel.from_xml_string(build_mjcf(task))
