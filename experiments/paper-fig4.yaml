# Paper Fig. 4: success rate of every method on the three pushing tasks, 3 seeds each.
# Budget: the `paper` profile (registry/profiles/paper.yaml): the paper's iterations and evaluation
# schedule, 1024 envs, the smallest count at which CAIMAN learned single_wall in the diagnosis
# (30-57 min per 1500-iteration run on one core of the machine of 2026-12-24, 87-89 on the earlier
# one; why: that file). Run: `caiman sweep
# paper-fig4` (resumable); the order that tests the paper's claims soonest: experiments/README.md.
description: Fig. 4 - six methods on single_object, single_wall and multi_wall, 3 seeds, single_wall CAIMAN 5 (56 runs).
seeds: [0, 1, 2]
groups:
  - tasks: [single_object, single_wall, multi_wall]
    methods: [heuristics, cai_kinematic, cai_learned, rnd_full, rnd_object, caiman]
  # single_wall CAIMAN also runs seeds 3-4: they are the residual sources of paper-transfer's
  # pretrained seeds 3-4 (seed k starts from seed k's residual), added because the transfer verdict
  # hung on one seed of three. Seeds 0-2 are the first group's runs, listed once.
  - tasks: [single_wall]
    methods: [caiman]
    seeds: [0, 1, 2, 3, 4]
iterations:
  single_object: 1500
  single_wall: 1500
  multi_wall: 2000
