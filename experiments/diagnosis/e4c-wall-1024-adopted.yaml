# Diagnosis rung E4c (reports/diagnosis/README.md): is single_wall learnable at 1024 envs under the
# design the ladder adopted? E4b asked it before E2 was adopted (one seed run, 0.000); the paper
# profile has since taken E2's PPO settings too, so the question moves here, and E4b stops at its
# one seed. One arm, CAIMAN (learnability, not the paper's comparison, which is E5's):
#   adopted-arena-1024   the paper profile's adopted choices written out (L*tanh mean, initial std
#                        0.5, fixed learning rate 3e-4, no observation normalisation), E4's arena
#                        (object kept in x [-1.0, 6.5], y [-3.0, 3.0] m), 1024 envs (10 240 samples
#                        per iteration), the paper's 1500 iterations and evaluation
# The 128-env control is E2b's fixed-no-norm arm (the same spec at 128 envs: 0.000 on every seed).
# It counts (single_wall learnable at 1024 envs) if the mean final success exceeds 0.1 with every
# seed above 0.000, E2b's rule.
# Run: caiman sweep experiments/diagnosis/e4c-wall-1024-adopted.yaml --workers 2 (resumable; ~80 min
# per run on the 2-core machine, two side by side on one thread each, which finishes two seeds sooner
# than one after another on two threads).
description: "Diagnosis E4c - single_wall CAIMAN at 1024 envs under the adopted design (E1's action handling, E2's PPO) with the arena, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_wall: 1500
# the adopted choices pinned, so the runs keep their identity whatever the profile adopts next
set:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
  task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
profiles:
  paper:
    set: {train.num_envs: 1024}
groups:
  - tasks: [single_wall]
    methods: [caiman]
    variant: adopted-arena-1024
