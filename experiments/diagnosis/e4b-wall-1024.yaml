# Diagnosis rung E4b (reports/diagnosis/README.md): E4's arena arm at 8x the samples. At 128 envs
# (E4) CAIMAN with E1's action handling ends at 0.000 on single_wall on every seed, with or without
# the arena; the box reaches the target in only ~1e-4 of training steps. Does 1024 envs (10 240
# samples per iteration, the same 1500 iterations and paper evaluation) make the wall learnable?
#   arena-1024   E4's adopted-arena arm (L*tanh mean, initial std 0.5, object kept in x [-1.0, 6.5],
#                y [-3.0, 3.0] m), 1024 envs
# Only the env count differs from E4; LR schedule and normalisation stay at their defaults until E2
# is complete. CAIMAN alone: learnability, not the paper's comparison (E5).
# Run: caiman sweep experiments/diagnosis/e4b-wall-1024.yaml --workers 1 (resumable; one worker so
# each run's wall time is also issue 20's measured 1024-env paper run).
description: "Diagnosis E4b - single_wall CAIMAN with E1's action handling and the arena at 1024 envs, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_wall: 1500
set:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
  # PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned
  # when the paper profile adopted E2's fixed 3e-4 without normalisation: its runs keep their identity.
  train.ppo.schedule: adaptive
  train.ppo.learning_rate: 1.0e-3
  train.policy.obs_normalization: true
profiles:
  paper:
    set: {train.num_envs: 1024}
groups:
  - tasks: [single_wall]
    methods: [caiman]
    variant: arena-1024
