"""`caiman bench`: measurements of the simulator and the trainer, no learning runs.

- env: `caiman bench env`, HL steps per second of the env against raw batched physics and a naive
  per-env loop (and the helpers the other benches share: random_commands, calls_per_second);
- robot: `caiman bench robot`, the same task with the Go2 (its LL policy) and with the planar base;
- train: `caiman bench train` (where one training iteration's time goes) and `caiman bench cai` (the
  CAI share), from real training iterations of the paper profile.

The benches read catalog tasks and build runs as orchestrate does, so this package sits above
orchestrate, beside report. Import the submodules by their full paths: this package imports nothing
(env and robot load torch and mujoco, train the trainer only inside a bench), and caiman.cli.bench
imports them inside each command, so that `caiman --help` stays fast.
"""
