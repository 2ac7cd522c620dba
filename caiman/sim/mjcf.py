"""MJCF constants that the scene (caiman.sim.scene) and the robot models (caiman.sim.go2) share.

A module of its own so that neither of the two imports the other for them.
"""

GRAVITY = 9.81

# Collision classes: bit 0 (1) is the ground, bit 1 (2) is pushing (robot, object, walls).
GROUND_BITS = 1
PUSH_BITS = 2
