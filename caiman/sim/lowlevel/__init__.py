"""Low levels: what turns a high-level base-velocity command into one HL step of physics.

- base: the interface (LowLevel) and one step's result (Advance).
- planar: the planar base's velocity servos.
- go2: the Go2 walked by its trained velocity-tracking policy; go2_policy: such a policy, loaded.

The policy is trained by caiman.lowlevel (`caiman lowlevel train`) on caiman.sim.go2_velocity and
resolved by caiman.orchestrate.lowlevel_policy, which hands it to the env loaded. This package
imports nothing: import the submodules by their full paths.
"""
