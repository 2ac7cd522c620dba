# Single wall (paper Fig. 3, middle): a wall across the straight line from the box to the target,
# so the box has to be pushed around it. The wall spans y in [-0.8, 0.8]; the box (half width
# 0.275 m) has to pass at |y| > 1.1 m. Layout otherwise as single_object.
#
# Layout rule (diagnosis rung E3, reports/diagnosis/README.md), the same for every task and method:
# the scripted pusher (caiman/sim/scripted.py) solves >= 90 % of 20 s episodes, and the same pusher
# blind to the walls fails (they block the straight push). Measured with `caiman probe task single_wall`,
# 128 episodes of seed 0 (isotropic friction): scripted 1.0, wall-blind 0.0.
description: Push a box around a wall that blocks the direct path to the target.
robot: planar
object:
  kind: box
  size: [0.55, 0.55, 0.5]
  mass: 5.5
  friction: 0.4
walls:
  - {x: 3.0, y: 0.0, yaw: 1.5708, length: 1.6, thickness: 0.1, height: 0.5}
target: {kind: fixed, xy: [4.5, 0.0]}
robot_init: {x: [-0.5, 0.5], y: [-0.5, 0.5], yaw: [-3.14159, 3.14159]}
object_init: {x: [1.3, 1.7], y: [-0.3, 0.3], yaw: [-0.4, 0.4]}
hl_dt: 0.2
ll_dt: 0.02
physics_dt: 0.01
episode_s: 20.0
success_threshold: 0.3
w1: 40.0          # Table II, wall tasks
randomization:
  object_mass: [4.5, 6.5]
  object_friction: [0.3, 0.5]
command_limits: {vx: 1.0, vy: 0.6, wz: 1.2}
