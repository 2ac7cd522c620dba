# Paper Fig. 8: the random-target wall task learnt with a residual trained from scratch against one
# initialised from a registered single_wall residual (residual-single_wall) and fine-tuned.
# The pretrained runs need that model: run paper-fig4 (or smoke) first, or `caiman transfer`.
# Budget: the `paper` profile (registry/profiles/paper.yaml): the paper's iterations and evaluation
# schedule, 1024 envs, the smallest count at which CAIMAN learned single_wall in the diagnosis
# (30-57 min per 1500-iteration run on one core of the machine of 2026-12-24, 87-89 on the earlier
# one; why: that file). Run: `caiman sweep
# paper-transfer` (resumable); the order that tests the paper's claims soonest: experiments/README.md.
description: Fig. 8 - CAIMAN on single_wall_random_target, from scratch vs. pretrained residual, 5 seeds.
# 5 seeds, not the paper's 3: with seeds 0-2 the verdict hung on one seed (pretrained 0.000 / 0.000 /
# 0.540, scratch 0.000 x3), and the rule for such a claim is two more seeds (5 in all).
seeds: [0, 1, 2, 3, 4]
groups:
  - tasks: [single_wall_random_target]
    methods: [caiman]
    variant: caiman-scratch
  - tasks: [single_wall_random_target]
    methods: [caiman]
    variant: caiman-pretrained
    residual_from: single_wall
    # Seed k starts from the residual of paper-fig4's single_wall CAIMAN run with seed k (same
    # profile), not from whichever single_wall run registered last.
    residual_run_in: paper-fig4
iterations:
  single_wall_random_target: 1500
