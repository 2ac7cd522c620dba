# Cart (paper Fig. 7): the single_object layout with the box replaced by a cart on two fixed
# wheels (rear) and two casters (front). It rolls easily along its x axis (rolling_friction) and
# resists sideways motion (friction, the fixed wheels' lateral grip): asymmetric dynamics that the
# kinematic prior, derived for a symmetric object, does not know about.
#
# Layout rule (diagnosis rung E3, reports/diagnosis/README.md), the same for every task and method:
# the scripted pusher (caiman/sim/scripted.py) solves >= 90 % of 20 s episodes. Measured with `caiman probe task cart`,
# 128 episodes of seed 0 (isotropic friction): scripted 0.98.
#
# Coasting rule (diagnosis rung E8), the same for every object: the robot can push but not pull or
# brake, so an object pushed at the robot's top forward speed (command_limits.vx, 1 m/s) and released
# must come to rest within the success threshold (0.3 m), or pushing it to the target cannot leave it
# there when the episode ends. `caiman probe task` reports it as the release distance (the longest over
# the corners of the mass and friction randomisation). The paper gives the cart's wheels, not their
# rolling resistance; rolling_friction is the smallest value, in steps of 0.01, that meets the rule,
# measured 2026-12-18 (release distance in m): 0.03 (the value before) 1.695, 0.10 0.505, 0.15 0.335,
# 0.16 0.313, 0.17 0.295. The box meets the rule as it is (0.169 m at its lowest friction, 0.3).
# E8 measured why it matters: at 0.03 CAIMAN ends 0.145 mean final success, at 0.1 0.877 (that
# comparison decided that a rule was needed, not the value).
description: Push a cart with two fixed wheels and two casters to a fixed target.
robot: planar
object:
  kind: cart
  size: [0.55, 0.55, 0.5]
  mass: 5.5
  friction: 0.8
  rolling_friction: 0.17   # coasting rule above (was 0.03)
target: {kind: fixed, xy: [4.0, 0.0]}
robot_init: {x: [-0.5, 0.5], y: [-0.5, 0.5], yaw: [-3.14159, 3.14159]}
object_init: {x: [1.3, 1.7], y: [-0.3, 0.3], yaw: [-0.4, 0.4]}
hl_dt: 0.2
ll_dt: 0.02
physics_dt: 0.01
episode_s: 20.0
success_threshold: 0.3
w1: 15.0          # single_object layout
randomization:
  object_mass: [4.5, 6.5]
  object_friction: [0.6, 1.0]
command_limits: {vx: 1.0, vy: 0.6, wz: 1.2}
