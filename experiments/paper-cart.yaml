# Paper Fig. 7: the cart (two fixed wheels, two casters) in the single_object layout.
# Budget: the `paper` profile (registry/profiles/paper.yaml): the paper's iterations and evaluation
# schedule, 128 envs chosen for a 2-core machine (why: that file). Run: `caiman sweep paper-cart` (resumable).
description: Fig. 7 - six methods on the cart task, 3 seeds (18 runs).
seeds: [0, 1, 2]
groups:
  - tasks: [cart]
    methods: [heuristics, cai_kinematic, cai_learned, rnd_full, rnd_object, caiman]
iterations:
  cart: 1500
