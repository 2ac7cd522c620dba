# Diagnosis rung E7 (reports/diagnosis/README.md, H6): does CAI-learned starve itself? Its dynamics
# MLP starts with a zero last layer, so it predicts no motion for every action and its CAI is exactly
# 0 at the start; the review saw the action-rate penalty win and the policy saturate and drive off,
# while offline the same model recovers the simulator's CAI (0.6x after 800 steps, 1.1x after 6000,
# from 4 %-contact data). Arms, CAI-learned with E1's action handling (L*tanh mean, initial std 0.5)
# on single_object (the calibration task), 3 seeds, the paper budget:
#   control            zero output layer, 4 model updates per iteration (the method as it is)
#   default-init       PyTorch's default init of the last layer: a nonzero CAI from the first step
#   updates-16         16 model updates per iteration: the model learns the contacts 4x faster
#   default-init-16    both
# A warm start (the model pre-trained on another run's data) is not an arm yet: it changes what the
# ablation measures (a model learned from this run's own experience), so it waits for these results.
# It counts (H6 confirmed) if an arm raises CAI-learned's mean final success by >= 0.2 with every
# seed above its control's; an adopted change applies to every learned model (CAIMAN's residual
# too), decided on single_object, never on the paper's comparison tasks.
# Run: caiman sweep experiments/diagnosis/e7-cai-learned.yaml --workers 2 (resumable).
description: "Diagnosis E7 - CAI-learned's start: output init and model updates per iteration on single_object, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
# PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned when the
# paper profile adopted E2's fixed 3e-4 without normalisation, so its runs keep their identity.
set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5, train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true}
groups:
  - tasks: [single_object]
    methods: [cai_learned]
    variant: control
  - tasks: [single_object]
    methods: [cai_learned]
    variant: default-init
    set: {train.dynamics.output_init: default}
  - tasks: [single_object]
    methods: [cai_learned]
    variant: updates-16
    set: {train.dynamics.updates_per_iteration: 16}
  - tasks: [single_object]
    methods: [cai_learned]
    variant: default-init-16
    set: {train.dynamics.output_init: default, train.dynamics.updates_per_iteration: 16}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
