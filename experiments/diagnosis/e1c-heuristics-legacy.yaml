# Diagnosis rung E1c (reports/diagnosis/README.md): E1b could not judge E1's action handling for the
# heuristics method, because heuristics learned in neither arm on single_object (0.008 vs 0.001), so
# "no seed that learns is lost" was empty. The first reproduction's heuristics did learn on
# single_object (0.45 mean final success) with the box's ground friction of that time, the
# axis-aligned model. This rung repeats E1b's two heuristics arms under that friction, where the
# baseline is known to learn, 3 seeds at the paper budget:
#   heuristics-baseline    clip, std 1.0 (today's defaults)
#   heuristics-tanh-std05  tanh, std 0.5 (E1's fix)
# The rule is E1b's, written before the runs: the fix passes for heuristics if its mean final
# success is at least the baseline's and no seed that learns under the baseline (>= 0.4) falls
# below 0.4. The friction is a setting chosen only so that the baseline learns; it is not adopted
# by this rung (the tasks keep the isotropic model, issue 18).
# Run: caiman sweep experiments/diagnosis/e1c-heuristics-legacy.yaml --workers 2 (resumable).
description: "Diagnosis E1c - E1's action handling for heuristics on single_object with the legacy axis-aligned box friction, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
set:
  task.object.ground_friction: axis_aligned
  # PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned
  # when the paper profile adopted E2's fixed 3e-4 without normalisation: its runs keep their identity.
  train.ppo.schedule: adaptive
  train.ppo.learning_rate: 1.0e-3
  train.policy.obs_normalization: true
groups:
  - tasks: [single_object]
    methods: [heuristics]
    variant: heuristics-baseline
    set: {train.action.bound: clip, train.ppo.init_noise_std: 1.0}
  - tasks: [single_object]
    methods: [heuristics]
    variant: heuristics-tanh-std05
    set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
