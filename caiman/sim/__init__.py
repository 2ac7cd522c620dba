"""MuJoCo backend: robots, scene (TaskSpec -> MJCF), low levels, the batched PushEnv, evaluation, rendering.

Import the submodules by their full paths (caiman.sim.env, caiman.sim.scene, ...): this package
imports nothing, so `import caiman.sim.robots.go2` (MJCF strings and numpy) does not load torch or rsl_rl.
The OMP_WAIT_POLICY and MUJOCO_GL defaults are set by `caiman/__init__.py`, which runs first.
"""
