# Diagnosis rung E1b (reports/diagnosis/README.md): is E1's action handling (mean bounded by
# L*tanh(mu/L), initial std 0.5), confirmed for CAIMAN, also right for the other methods? The design
# must be the same for every method, and on the test suite's easy task heuristics never learned
# under it (one seed). single_object (the calibration task), 3 seeds, the paper budget; the two E1
# arms that matter, for heuristics and RND-object:
#   <method>-baseline    clip, std 1.0 (today's defaults)
#   <method>-tanh-std05  tanh, std 0.5 (E1's fix)
# It counts for adoption if no method loses: every method's mean final success with the fix is at
# least its baseline's, and no seed that learns under the baseline (>= 0.4) falls below 0.4.
# Run: caiman sweep experiments/diagnosis/e1b-action-methods.yaml --workers 2 (resumable).
description: "Diagnosis E1b - E1's action handling for heuristics and RND-object on single_object, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
# PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned when the
# paper profile adopted E2's fixed 3e-4 without normalisation, so its runs keep their identity.
set: {train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true}
groups:
  - tasks: [single_object]
    methods: [heuristics]
    variant: heuristics-baseline
    set: {train.action.bound: clip, train.ppo.init_noise_std: 1.0}
  - tasks: [single_object]
    methods: [heuristics]
    variant: heuristics-tanh-std05
    set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5}
  - tasks: [single_object]
    methods: [rnd_object]
    variant: rnd_object-baseline
    set: {train.action.bound: clip, train.ppo.init_noise_std: 1.0}
  - tasks: [single_object]
    methods: [rnd_object]
    variant: rnd_object-tanh-std05
    set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
