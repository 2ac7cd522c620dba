# The paper's budget: 10 HL steps per iteration, evaluation every 100 iterations over 800 episodes.
# Iteration counts per task come from each experiment (Fig. 4: 1500 / 1500 / 2000; cart 1500;
# transfer 1500).
#
# Budget choice for a 2-core machine (issue 9). The paper trains thousands of envs on a GPU; here
# num_envs is the one free knob that sets the wall time. 128 envs x 10 steps = 1280 samples per
# iteration: CAIMAN learned single_object at it (0.95 success at 1500, reports/learning-curves/),
# and a run costs ~0.4 s per iteration on one core (~10-17 min per 1500-iteration run, depending on
# what else runs). The three experiments hold 126k iterations (fig4 90k, cart 27k, transfer 9k):
# about 8-12 h at two workers, spread over sessions (`caiman sweep` resumes). Kept as they are: the
# iteration counts (the figures' x-axes), the physics (dt 0.01, 20 substeps per HL step: the planar
# contact is stable there, coarser steps were not measured) and the 800 eval episodes (success
# estimates within +-3.5 points; cutting them to 200 would save ~9% of a run, not worth the noise).
# Measured since (session 4): at 128 envs no method succeeds on single_wall, and a 512-env CAIMAN run
# (38 min on one core) does not either, while a scripted detour solves the layout in 75% of episodes.
# The wall tasks may need the paper's GPU-scale env counts; reports/README.md has the numbers.
# Decision (session 5): the wall tasks keep 128 envs too. 4x the envs did not move single_wall off
# zero, and the next step worth trying, Isaac-Lab-like 4096 envs, costs ~5 h per run on one core
# (~240 core-hours, ~5 days of this machine, for the 42 wall and transfer runs). So the wall results
# are measured at 128 envs, complete, and reports/README.md says that they do not test the paper's
# wall claims at the paper's scale.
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
  The paper's iterations, evaluation (every 100 iterations, 800 episodes) and physics with 128 envs,
  chosen for a 2-core machine: the three paper experiments in about 8-12 h (why: registry/profiles/paper.yaml).
set:
  train.num_envs: 128
# The design choices this profile adopts (the comments above): beneath an experiment's own `set`,
# so a diagnosis arm that sets one of these fields keeps its value.
defaults:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
