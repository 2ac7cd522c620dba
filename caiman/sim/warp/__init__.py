"""The MuJoCo Warp backend: env (WarpPushEnv, PushEnv's batched pushing task on one `mujoco_warp` Data of
N worlds) and runtime (warp itself: kernel cache, sizes, per-world model fields). Needs the `warp`
extra; only caiman.sim.backend.make_env imports this package, inside the function, when a run's
train.backend is warp (the trainer's env and its evaluations; evaluation GIFs stay on the C backend).

The same task, the same interface and the same episode logic as caiman.sim.env.PushEnv, for both
robots (caiman.sim.warp.lowlevel: the planar base, the Go2 under its LL policy): initial states from caiman.sim.spawn.sample_initial with the numpy Generator PushEnv seeds
(default_rng(seed)), drawn in PushEnv's order (object mass and friction, then poses), so both backends
start from the same states for the same seed; observations in caiman.sim.layout's columns, as float32
torch tensors on the env's device; the same command clipping, success, timeout, arena and instability
rules. Physics runs in float32 on warp's device ("cpu" here, "cuda:N" on a GPU), read and written
through zero-copy `wp.to_torch` views of the warp arrays; observations are built from those views.

Differences from the C backend (mujoco.batch), all inherent to mujoco_warp 4.0.0:
- float32 physics and `opt.tolerance` raised to 1e-6: trajectories agree with C to ~1e-6 m for the median
  world; contact chaos (sliding box corners) and the servos' force limit (150 N computes as 149.99998 and
  is not counted as clamped) amplify that to millimetres in a few worlds (tests/test_warp_parity.py);
- no SimulationError and no auto-reset: a world is unstable when its qpos or qvel is NaN or runs away
  (PushEnv's MAX_SPEED, MAX_DISTANCE) or its contact/constraint buffers overflowed (nconmax, njmax are
  sized here from the scene's colliding pairs); it is then reset and counted, as in PushEnv;
- the derived constants of randomised worlds (invweights, subtree masses, actuator_acc0) are recomputed
  in float32 by `mujoco_warp.set_const` for all worlds at once (C: mj_setConst per reset world).

One HL step is hl_dt / timestep calls of `mujoco_warp.step`: for the planar base one captured graph,
for the Go2 one graph per LL step (its substeps) with the LL policy run between them. On CUDA
graphs are the default; this path is UNTESTED (written on a machine without a GPU): warm-up, capture and stream
ordering follow mjlab. graph=True captures on the CPU device too (tested: bit-identical to eager).
"""
