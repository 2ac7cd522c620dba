# Diagnosis rung E1 (reports/diagnosis/README.md): does the HL action handling let exploration
# collapse? CAIMAN on single_object, the task the CAI parameters were calibrated on (never a task of
# the final comparison), 3 seeds, the paper profile's budget (1500 iterations, 128 envs, evaluation
# every 100 iterations over 800 episodes) for every arm. Only the action handling differs:
#   baseline    the Gaussian mean unbounded, initial std 1.0, samples clipped to the limits in the env,
#               the action-rate penalty (w3) on the clipped command (the design of the first reproduction)
#   tanh        mean bounded to L*tanh(mu/L)
#   std05       initial std 0.5 (Isaac Lab's navigation task's init_std)
#   tanh-std05  both
#   tanh-std05-raw  both, and w3 on the raw sampled action (Isaac Lab's action_rate_l2)
# It counts if every seed of a fix reaches >= 0.4 final eval success with command saturation
# (eval/command_saturation, the share of command components at a limit) below 30 %.
# Every arm sets both fields, so the arms keep their meaning (and hashes) whatever the defaults are.
# Run: caiman sweep experiments/diagnosis/e1-action.yaml --workers 2 (resumable).
description: "Diagnosis E1 - HL action handling: CAIMAN single_object, 5 arms x 3 seeds at the paper budget."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
# PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned when the
# paper profile adopted E2's fixed 3e-4 without normalisation, so its runs keep their identity.
set: {train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true}
groups:
  - tasks: [single_object]
    methods: [caiman]
    variant: baseline
    set: {train.action.bound: clip, train.ppo.init_noise_std: 1.0}
  - tasks: [single_object]
    methods: [caiman]
    variant: tanh
    set: {train.action.bound: tanh, train.ppo.init_noise_std: 1.0}
  - tasks: [single_object]
    methods: [caiman]
    variant: std05
    set: {train.action.bound: clip, train.ppo.init_noise_std: 0.5}
  - tasks: [single_object]
    methods: [caiman]
    variant: tanh-std05
    set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5}
  - tasks: [single_object]
    methods: [caiman]
    variant: tanh-std05-raw
    set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5, train.action.rate_penalty_on: action}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
