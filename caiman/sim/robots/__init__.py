"""Robots as data: each module holds one robot's MJCF, its names and constants, and its scene parts.

- planar: the planar base (a Go2-sized box with velocity actuators), the paper's pushing experiments.
- go2: the Unitree Go2 (free base, 12 PD position servos), walked by a trained low-level policy.

Each gives `scene_parts(...) -> mjcf.RobotParts` (its <option>, body, actuators and extra sensors),
which caiman.sim.scene places in a task's world. Nothing here imports torch.
"""
