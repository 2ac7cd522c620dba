# The paper's budget: 10 HL steps per iteration, evaluation every 100 iterations over 800 episodes.
# Iteration counts per task come from each experiment (Fig. 4: 1500 / 1500 / 2000; cart 1500;
# transfer 1500).
#
# Budget (issue 24, chosen from diagnosis rung E4c, reports/diagnosis/README.md): 1024 envs x 10 HL
# steps = 10 240 samples per iteration, the same for every task and method of the three paper
# experiments. 1024 is the smallest env count in the ladder (which tried 128 and 1024) at which
# CAIMAN learned the adopted single_wall: E4c, 1500 iterations, 0.000 / 0.873 / 0.000, the first
# wall success of any run here; at 128 envs under this design CAIMAN ends at 0.000 on every seed
# (E2b's fixed-no-norm arm, reproduced bit for bit by E5), as did all 18 single_wall runs of the
# first reproduction. That 1024 envs learn it on every seed is not shown, and E4c ran with E4's
# arena (an object-out-of-bounds termination), which this profile adopted later for the wall
# tasks (E10, below; at 128 envs E4 had found it changed neither target visits nor success).
# Measured cost on the first 2-core machine: 87-89 min per 1500-iteration run with two runs side by side, one thread each (E4c; ~3.5 s per iteration:
# physics, CAI over K^2 sampled commands and PPO's 20 minibatch steps each grow with the env count);
# multi_wall's 2000 iterations scale to ~116 min (not measured). The three experiments' 78 runs take
# ~61 h on two lanes there (30-57 min per run and ~24-35 h on the faster 2-core machine of 2026-12-24),
# so they run over several sessions in the order that tests the paper's claims
# soonest (experiments/README.md). Kept as they are: the iteration counts (the figures' x-axes), the
# physics (dt 0.01, 20 substeps per HL step) and the 800 eval episodes (success within +-3.5
# points).
# History: the first reproduction (issue 9) ran at 128 envs, ~15 min per run, chosen for this
# machine; single_object was learnable there, the wall tasks were not (its results:
# reports/archive/first-reproduction/). Diagnosis rungs at 128 envs pin that count in their own `profiles.paper`, so their runs
# keep their identity.
#
# The HL action handling (adopted 2026-12-23 from diagnosis rungs E1, E1b and E1c,
# reports/diagnosis/README.md; the paper does not state it): the Gaussian's mean is bounded by
# L*tanh(mu/L) inside the command limits L, and its initial std is 0.5 instead of 1.0 (at or above
# the limits 1.0 / 0.6 / 1.2, so most samples were clipped). With the unbounded mean and std 1.0,
# 71-98 % of the final commands sat at a limit, and CAIMAN lost a single_object seed (0.016). With
# both changes every CAIMAN seed learned single_object (0.958 / 0.951 / 0.555, saturation <= 0.14),
# RND-object went 0.044 -> 0.741 mean (every seed), and heuristics, where it learns at all (E1c,
# the legacy box friction), 0.020 -> 0.346; the rule written before the runs (no method loses) is
# met. The spec defaults stay the first reproduction's (clip, 1.0), so its runs keep their
# identity; its exports record those two values in their export.json.
#
# PPO's learning rate and the observation normalisation (adopted 2026-12-23 from rungs E2 and E2c;
# the paper does not state them): a fixed learning rate of 3e-4 instead of rsl-rl's adaptive-KL
# schedule from 1e-3, and no running normalisation of the policy's and critic's inputs. Under the
# adaptive schedule the learning rate sat at or near its 1e-5 floor (median 1.0-3.4e-5 in most runs
# of every rung). With both changes every CAIMAN seed ended single_object at >= 0.797 (0.797 / 0.934
# / 0.838, mean 0.856, against 0.958 / 0.951 / 0.555, mean 0.821), RND-object at 0.951 / 0.966 /
# 0.968 against 0.844 / 0.680 / 0.699, heuristics (legacy box friction, where it learns) at 0.924 /
# 0.973 / 0.884 against 0.800 / 0.000 / 0.237: E1's no-method-loses rule is met (no mean falls, no
# seed that learns falls below 0.4). E2's own criterion, the first 0.5 reached earlier on every
# seed, is missed by CAIMAN's seed 0 (iteration 800 against 700). The spec defaults stay the first
# reproduction's (adaptive, 1e-3, normalised inputs).
description: >-
  The paper's iterations, evaluation (every 100 iterations, 800 episodes) and physics with 1024 envs,
  the smallest count at which CAIMAN learned single_wall (diagnosis E4c): 30-57 min per 1500-iteration
  run on one core of the 2-core machine of 2026-12-24 (87-89 min on the earlier one), the three paper
  experiments in ~24-35 h there on 2 cores (why: registry/profiles/paper.yaml).
set:
  train.num_envs: 1024
# The design choices this profile adopts (the comments above): beneath an experiment's own `set`,
# so a diagnosis arm that sets one of these fields keeps its value.
defaults:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
# The wall tasks' arena (adopted 2026-12-24 from diagnosis rung E10, reports/diagnosis/README.md;
# the paper does not state one): the object must stay in an axis-aligned box round the task, and
# leaving it ends the episode as a failure (no bootstrap). At 1024 envs without it CAIMAN and
# CAI-kinematic ran the box 5-18 m away and never succeeded on single_wall (0.000 on all six runs);
# E10's rule (written before its runs): adopted if the arena lifts the mean final success by more
# than 0.1 for two of the three methods the wall claims name and lowers none by more than 0.1.
# single_wall keeps the arena E10 and E4c ran (E4's); multi_wall's and the random-target task's come
# from `caiman probe arena TASK` (the scripted pusher's object path and the target, 128 episodes of
# seed 0, with 1.3 m to spare on every side, symmetric about y = 0, rounded out to 0.5 m). That probe
# reads single_wall's path as x [1.30, 4.58], y [-2.01, 0.30] m: E4's arena, drawn from an earlier
# pusher whose path stayed within |y| <= 1.7 m, holds it with 0.99 m to spare in y.
task_defaults:
  single_wall:
    task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
  multi_wall:
    task.arena: {x: [0.0, 7.0], y: [-3.5, 3.5]}
  single_wall_random_target:
    task.arena: {x: [0.0, 6.5], y: [-3.5, 3.5]}
