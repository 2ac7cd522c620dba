# Diagnosis rung E9 (reports/diagnosis/README.md): does the adopted design (E1's action handling, E2's
# PPO settings) cost any method that no rung has checked it for? The adoption must hold for every
# method, and its no-method-loses rule was measured for CAIMAN (E1, E2), RND-object and heuristics
# (E1b, E1c, E2c) only. E6 then found that on single_object a CAIMAN bonus raised to the prior's
# scale drives the box ~14 m away (final success 0.000-0.001), so CAI-kinematic, whose bonus is that
# scale by construction, is the method most at risk. single_object (the calibration task), 3 seeds,
# the paper budget, two arms per method:
#   <method>-first-design  the first reproduction's design on today's task (clip, initial std 1.0,
#                          rsl-rl's adaptive schedule from 1e-3, normalised inputs)
#   <method>-adopted       the paper profile as it is (tanh, std 0.5, fixed 3e-4, no normalisation)
# Rule (E1b's, written before the runs): the adopted design holds for a method if its mean final
# success is at least the first design's and no seed that learns under the first design (>= 0.4)
# falls below 0.4. A method that loses is reported as such beside the adoption's reason in
# registry/profiles/paper.yaml; reverting or changing the design would need a rung of its own.
# CAI-kinematic runs first (`--method cai_kinematic-first-design --method cai_kinematic-adopted`:
# --method selects by the variant label), then RND-full and CAI-learned.
# (The first design is written once, as the YAML anchor &first-design.)
# Run: caiman sweep experiments/diagnosis/e9-adopted-other-methods.yaml --workers 2 (resumable).
description: "Diagnosis E9 - the adopted design against the first one for CAI-kinematic, RND-full and CAI-learned on single_object, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
groups:
  - tasks: [single_object]
    methods: [cai_kinematic]
    variant: cai_kinematic-first-design
    set: &first-design {train.action.bound: clip, train.ppo.init_noise_std: 1.0, train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true}
  - tasks: [single_object]
    methods: [cai_kinematic]
    variant: cai_kinematic-adopted
  - tasks: [single_object]
    methods: [rnd_full]
    variant: rnd_full-first-design
    set: *first-design
  - tasks: [single_object]
    methods: [rnd_full]
    variant: rnd_full-adopted
  - tasks: [single_object]
    methods: [cai_learned]
    variant: cai_learned-first-design
    set: *first-design
  - tasks: [single_object]
    methods: [cai_learned]
    variant: cai_learned-adopted
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
