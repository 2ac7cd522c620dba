# The runs `caiman tune` trains to calibrate the CAI parameters for this MuJoCo backend (issue 6):
# CAIMAN on the two tasks the paper's Table II tunes on, one seed, at a budget short enough that a
# study fits in an afternoon on 2 cores (experiments/tune/cai-calibration.yaml is the search space).
description: CAIMAN on single_object and single_wall, one seed, short budget - the calibration runs.
default_profile: calibration
seeds: [0]
groups:
  - tasks: [single_object, single_wall]
    methods: [caiman]
iterations:
  single_object: 500   # CAIMAN at sigma 0.5 reached 0.5-0.8 success here at the paper profile
  single_wall: 700
profiles:
  calibration:
    description: The paper profile's envs, fewer eval episodes (200 per eval every 100 iterations).
    set:
      train.num_envs: 128
      train.eval_interval: 100
      train.eval_episodes: 200
      train.eval_num_envs: 200
  calibration-check:
    description: The calibration budget on two other seeds, to re-rank the study's best points.
    seeds: [1, 2]
    set:
      train.num_envs: 128
      train.eval_interval: 100
      train.eval_episodes: 200
      train.eval_num_envs: 200
