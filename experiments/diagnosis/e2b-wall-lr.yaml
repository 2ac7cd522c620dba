# Diagnosis rung E2b (reports/diagnosis/README.md, H2 on the wall task): E2 confirmed that the
# adaptive-KL schedule holds PPO's learning rate at its floor (1e-5 to 3e-5) on single_object, and E4
# measured the same floor on single_wall (1.0-3.4e-5), where CAIMAN never scored. Does a fixed
# learning rate, with or without observation normalisation, make single_wall learnable at the paper
# budget? CAIMAN, E1's action handling and E4's arena, 3 seeds, 1500 iterations at 128 envs:
#   fixed           train.ppo.schedule fixed at 3e-4 (E2's value: the common PPO default; the paper
#                   gives none)
#   fixed-no-norm   the same and no observation normalisation (E2's best arm on single_object)
# The control is E4's adopted-arena arm (the same specs but the schedule: reports/diagnosis/e4-wall/,
# 0.000 on all three seeds), so it is not rerun. single_wall is one of the paper's comparison tasks:
# this rung asks only whether CAIMAN can learn it; any schedule adopted applies to every method and
# must also hold on single_object (E2) and for the other methods (run like E1b).
# It counts if an arm's mean final success exceeds 0.1 with every seed above E4's control.
# Run: caiman sweep experiments/diagnosis/e2b-wall-lr.yaml --workers 2 (resumable).
description: "Diagnosis E2b - single_wall CAIMAN with a fixed PPO learning rate, with and without observation normalisation, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_wall: 1500
set:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  # normalised inputs as this rung ran them (pinned when the paper profile adopted E2's no-normalisation)
  train.policy.obs_normalization: true
groups:
  - tasks: [single_wall]
    methods: [caiman]
    variant: fixed
  - tasks: [single_wall]
    methods: [caiman]
    variant: fixed-no-norm
    set: {train.policy.obs_normalization: false}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
