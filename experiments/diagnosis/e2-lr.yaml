# Diagnosis rung E2 (reports/diagnosis/README.md): does PPO's learning rate sit at its floor, and does
# observation normalisation drive it there? CAIMAN on single_object (the calibration task, never one
# of the final comparison), 3 seeds, the paper profile's budget for every arm, all on E1's action
# handling (mean bounded by L*tanh, initial std 0.5: the arm whose every seed passed E1's rule).
#   tanh-std05    (the control) E1's arm of that name, the same spec: rsl-rl's adaptive-KL schedule from 1e-3 (desired KL 0.01, clamped
#                 to [1e-5, 1e-2]), observation normalisation on
#   fixed         a fixed learning rate of 3e-4 (the common PPO default; the paper gives none)
#   no-norm       observation normalisation off (Isaac Lab's navigation task has it off)
#   fixed-no-norm both
# It counts if the learning rate stays >= 1e-4 (median over the run) and the first evaluation at or
# above 0.5 success comes earlier than the control's, on the per-seed numbers.
# Run: caiman sweep experiments/diagnosis/e2-lr.yaml --workers 2 (resumable).
description: "Diagnosis E2 - PPO learning-rate schedule and observation normalisation: CAIMAN single_object, 4 arms x 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
# PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned when the
# paper profile adopted E2's fixed 3e-4 without normalisation, so its runs keep their identity.
set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5, train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true}
groups:
  - tasks: [single_object]
    methods: [caiman]
    variant: tanh-std05
  - tasks: [single_object]
    methods: [caiman]
    variant: fixed
    set: {train.ppo.schedule: fixed, train.ppo.learning_rate: 3.0e-4}
  - tasks: [single_object]
    methods: [caiman]
    variant: no-norm
    set: {train.policy.obs_normalization: false}
  - tasks: [single_object]
    methods: [caiman]
    variant: fixed-no-norm
    set: {train.ppo.schedule: fixed, train.ppo.learning_rate: 3.0e-4, train.policy.obs_normalization: false}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
