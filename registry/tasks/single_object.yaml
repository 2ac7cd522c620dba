# Single object (paper Fig. 3, left): push one box to a fixed target on open ground.
#
# Values the paper leaves open, chosen here and shared by every task:
# - the box is the hardware box (0.55 x 0.55 x 0.5 m, 5.5 kg), friction ~ a box on a floor;
# - the robot (planar base, Go2-sized 0.70 x 0.31 x 0.3 m, 15 kg) starts near the origin with any
#   heading, at least 0.8 m (centre to centre) from the box, so they never start in contact
#   (front contact is at 0.35 + 0.275 = 0.625 m, the farthest corner contact ~0.77 m);
# - eps_s = 0.3 m: the box centre within about half a box width of the target;
# - command limits near a Go2 low level's range: |vx| <= 1 m/s, |vy| <= 0.6 m/s, |wz| <= 1.2 rad/s.
#
# Layout rule (diagnosis rung E3, reports/diagnosis/README.md), the same for every task and method:
# the scripted pusher (caiman/sim/scripted.py) solves >= 90 % of 20 s episodes. Measured with `caiman probe task single_object`,
# 128 episodes of seed 0 (isotropic friction): scripted 1.0.
description: Push a box 2.5 m to a fixed target on open ground.
robot: planar
object:
  kind: box
  size: [0.55, 0.55, 0.5]
  mass: 5.5
  friction: 0.4
target: {kind: fixed, xy: [4.0, 0.0]}
robot_init: {x: [-0.5, 0.5], y: [-0.5, 0.5], yaw: [-3.14159, 3.14159]}
object_init: {x: [1.3, 1.7], y: [-0.3, 0.3], yaw: [-0.4, 0.4]}
hl_dt: 0.2
ll_dt: 0.02
physics_dt: 0.01
episode_s: 20.0
success_threshold: 0.3
w1: 15.0          # Table II, single object
randomization:
  object_mass: [4.5, 6.5]
  object_friction: [0.3, 0.5]
command_limits: {vx: 1.0, vy: 0.6, wz: 1.2}
