# Multi-wall (paper Fig. 3, right): two staggered walls. The first (x = 2.6) spans y in
# [-0.4, 1.2], the second (x = 4.0) spans y in [-1.2, 0.4]; the target lies behind both. The box
# can slalom (below the first, above the second) or pass below both, the scripted pusher's route.
#
# Layout rule (diagnosis rung E3, reports/diagnosis/README.md), the same for every task and method:
# the scripted pusher (caiman/sim/scripted.py) solves >= 90 % of 20 s episodes, and the same pusher
# blind to the walls fails (they block the straight push). Measured with `caiman probe task
# multi_wall`, 128 episodes of seed 0 (isotropic friction): scripted 0.99, wall-blind 0.0.
description: Push a box through a slalom of two staggered walls.
robot: planar
object:
  kind: box
  size: [0.55, 0.55, 0.5]
  mass: 5.5
  friction: 0.4
walls:
  - {x: 2.6, y: 0.4, yaw: 1.5708, length: 1.6, thickness: 0.1, height: 0.5}
  - {x: 4.0, y: -0.4, yaw: 1.5708, length: 1.6, thickness: 0.1, height: 0.5}
target: {kind: fixed, xy: [5.4, 0.0]}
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
