"""Training, evaluating and reporting the Go2 low-level policy (`caiman lowlevel ...`).

An upper layer: it uses learn, track, orchestrate and report, and nothing below imports it. The
velocity-tracking env itself is caiman.sim.go2_velocity, its spec caiman.spec.lowlevel.
"""
