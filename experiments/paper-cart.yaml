# Paper Fig. 7: the cart (two fixed wheels, two casters) in the single_object layout.
description: Fig. 7 - six methods on the cart task, 3 seeds (18 runs).
seeds: [0, 1, 2]
groups:
  - tasks: [cart]
    methods: [heuristics, cai_kinematic, cai_learned, rnd_full, rnd_object, caiman]
iterations:
  cart: 1500
