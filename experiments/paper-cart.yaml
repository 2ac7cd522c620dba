# Paper Fig. 7: the cart (two fixed wheels, two casters) in the single_object layout.
# Budget: the `paper` profile (registry/profiles/paper.yaml): the paper's iterations and evaluation
# schedule, 1024 envs, the smallest count at which CAIMAN learned single_wall in the diagnosis
# (30-57 min per 1500-iteration run on one core of the machine of 2026-12-24, 87-89 on the earlier
# one; why: that file). Run: `caiman sweep
# paper-cart` (resumable); the order that tests the paper's claims soonest: experiments/README.md.
description: Fig. 7 - six methods on the cart task, 3 seeds (18 runs).
seeds: [0, 1, 2]
groups:
  - tasks: [cart]
    methods: [heuristics, cai_kinematic, cai_learned, rnd_full, rnd_object, caiman]
iterations:
  cart: 1500
