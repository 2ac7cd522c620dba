# Diagnosis rung E2c (reports/diagnosis/README.md): E2's steadiest arm for CAIMAN on single_object was
# a fixed learning rate of 3e-4 without observation normalisation (every seed >= 0.797, mean 0.856
# against the control's 0.821). The schedule and the normalisation are PPO's, so they would change
# every method: is the arm also right for the other methods? Like E1b, on E1's action handling
# (mean bounded by L*tanh, initial std 0.5), 3 seeds at the paper budget, on single_object:
#   rnd_object-fixed-no-norm   RND-object, isotropic box friction (the tasks' own)
#   heuristics-fixed-no-norm   heuristics, with E1c's legacy axis-aligned box friction (under the
#                              isotropic model heuristics learned in no E1b arm, so no rule could fail)
# The controls are not rerun: they are E1b's rnd_object-tanh-std05 and E1c's heuristics-tanh-std05
# (the same specs but the two fields; reports/diagnosis/e1b-action-methods/ and e1c-heuristics-legacy/).
# The rule is E1b's, written before the runs: the arm passes if no method loses, i.e. each method's
# mean final success is at least its control's, and no seed that learns under the control (>= 0.4)
# falls below 0.4.
# Run: caiman sweep experiments/diagnosis/e2c-lr-methods.yaml --workers 2 (resumable).
description: "Diagnosis E2c - E2's fixed learning rate without observation normalisation for RND-object and heuristics on single_object, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
set:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
groups:
  - tasks: [single_object]
    methods: [rnd_object]
    variant: rnd_object-fixed-no-norm
  - tasks: [single_object]
    methods: [heuristics]
    variant: heuristics-fixed-no-norm
    set: {task.object.ground_friction: axis_aligned}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
