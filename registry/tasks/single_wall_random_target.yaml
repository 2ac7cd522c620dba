# Random-target wall task (paper Fig. 8): single_wall with the target drawn at every reset in an
# area behind the wall. Used to test transfer of the residual dynamics learnt on single_wall.
# The paper says "an area in front of the wall"; read here as the wall's face toward the target
# (behind it as seen from the robot's start, around single_wall's fixed target at (4.5, 0)), because
# the task is single_wall with its fixed target randomised: an area on the robot's side of the wall
# would leave the wall out of the way (the object starts at x 1.3-1.7, the wall stands at x 3.0),
# fail the layout rule below (the wall must block the straight push), and leave nothing for a
# residual learnt against the wall to transfer.
#
# Layout rule (diagnosis rung E3, reports/diagnosis/README.md), the same for every task and method:
# the scripted pusher (caiman/sim/scripted.py) solves >= 90 % of 20 s episodes, and the same pusher
# blind to the walls fails (they block the straight push). Measured with `caiman probe task single_wall_random_target`,
# 128 episodes of seed 0 (isotropic friction): scripted 1.0, wall-blind 0.0.
description: single_wall with the target sampled in an area behind the wall.
robot: planar
object:
  kind: box
  size: [0.55, 0.55, 0.5]
  mass: 5.5
  friction: 0.4
walls:
  - {x: 3.0, y: 0.0, yaw: 1.5708, length: 1.6, thickness: 0.1, height: 0.5}
target: {kind: area, x: [4.0, 5.0], y: [-1.0, 1.0]}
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
