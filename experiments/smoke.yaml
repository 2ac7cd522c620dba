# Smoke: every method on two tasks, one seed, at the smoke profile's tiny budget (a few minutes on
# 2 cores). It exercises the whole pipeline; it is not expected to learn. single_wall is in it so
# that `caiman transfer --from single_wall --profile smoke` finds a registered residual afterwards.
description: Six methods x {single_object, single_wall} x 1 seed at a tiny budget.
default_profile: smoke
seeds: [0]
groups:
  - tasks: [single_object, single_wall]
    methods: [heuristics, cai_kinematic, cai_learned, rnd_full, rnd_object, caiman]
