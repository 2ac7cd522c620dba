# CAIMAN: CAI bonus from a kinematic prior plus a learned residual, f = f_kin + f_res.
#
# Table II coefficients: w2b = 40, w3 = -5e-3, alpha1 = 12e-5, alpha2 = 1.5e-6; w1 comes from the task.
#
# sigma (not in the paper): alpha1 and alpha2 are absolute CAI values set for Isaac Sim's scales.
# For a small spread of the predicted means r_CAI ~ tr(Cov_k mu_k) / (2 sigma^2) (caiman/learn/influence.py). In
# contact the prior moves the box by dt * (a . d) with a . d uniform over +-0.3 m/s, so
# tr(Cov) ~ 0.2^2 * 0.6^2 / 12 = 1.2e-3 m^2 and r_CAI ~ 6e-4 / sigma^2 (measured with the prior:
# 2.3e-4 at sigma 1.6, 2.35e-3 at 0.5, 0.185 at 0.05). The bonus w2 * r grows like r^2 / alpha2 once
# r > alpha1, so sigma sets how strongly contact pays:
#   sigma 1.6: in-contact CAI ~2 alpha1, w2 ~ 110, bonus ~0.03 per step, below the action-rate
#              penalty of a random policy (~0.01-0.02): single_object at 128 envs, seed 0, stayed at
#              0.00 success up to iteration 400 (eval every 100 over 800 episodes);
#   sigma 0.5: in-contact CAI ~20 alpha1, w2 ~ 1.6e3, bonus ~3.7 per step against w1 = 15 for being at
#              the target: the same run reached 0.05 / 0.04 / 0.20 / 0.48 at iterations 100-400;
#   sigma 0.05: w2 ~ 1e5, a bonus of ~1.8e4 per step that drowns the task reward.
# So sigma = 0.5 m keeps alpha1 as "CAI above which influence is rewarded more" (any real push is
# above it, no push is below it) and alpha2 as the rate, with the task reward still dominant at the
# goal.
#
# Calibration (issue 6) of sigma, alpha1, alpha2, w2b, eps_p on this MuJoCo backend:
#   caiman tune calibrate-cai --space experiments/tune/cai-calibration.yaml --study cai-calibration \
#       --trials 24 --workers 2
# objective: mean normalised AUC of eval success of CAIMAN on single_object (500 iterations) and
# single_wall (700), seed 0, 128 envs, eval every 100 over 200 episodes (experiments/calibrate-cai.yaml);
# TPE (seed 0) over sigma [0.2, 1.6] log, alpha1 [1.2e-5, 1.2e-3] log, alpha2 [1.5e-7, 1.5e-5] log,
# w2b [10, 80], eps_p [0.6, 1.0], the values below enqueued as trial 0; median pruning after 400
# iterations. 24 trials, 7 complete, 17 pruned, in 60 min with 2 workers (the re-check: 27 min more).
#   best    trial 0 = the values below          objective 0.117 (single_object AUC 0.234)
#   next    trial 7: sigma 0.308, alpha1 3.67e-4, alpha2 9.1e-7, w2b 22.8, eps_p 0.90     0.073
#           trial 6: sigma 0.470, alpha1 1.05e-4, alpha2 2.7e-7, w2b 78.8, eps_p 0.61     0.062
# Re-check of these three on seeds 1 and 2 (experiments/tune/cai-calibration-check.yaml, study
# cai-calibration-check), single_object AUC on seeds 0 / 1 / 2:
#   the values below  0.234 / 0.114 / 0.005  (mean 0.118)
#   trial 7           0.145 / 0.009 / 0.056  (mean 0.070)
#   trial 6           0.124 / 0.067 / 0.013  (mean 0.068)
# So the values below stand. Seed-to-seed spread is as large as the differences between points,
# and no trial reached any success on single_wall within 700 iterations (AUC 0, once 0.0007): the
# study ranked single_object learning speed only; single_wall needs a longer budget than a study
# of this size could afford on 2 cores. Paper (Table II, Isaac Sim scales): w2b 40, alpha1 12e-5,
# alpha2 1.5e-6; sigma and eps_p are not given. cai_kinematic and cai_learned use the same values
# (tests/test_spec.py checks that the ablations differ from CAIMAN only in the dynamics model).
# eps_p = 0.75 m: the largest robot-box centre distance at which they can touch (~0.77 m, corner to corner).
description: Kinematic prior + learned residual dynamics (the paper's method).
label: CAIMAN
bonus: cai
dynamics: residual
K: 64
action_deviation: [0.3, 0.3, 0.4]
sigma: 0.5          # calibrated (above); the paper gives none
eps_p: 0.75         # calibrated (above); the paper gives none
w1: null
w2b: 40.0           # calibrated; paper 40
w3: -5.0e-3
alpha1: 12.0e-5     # calibrated; paper 12e-5
alpha2: 1.5e-6      # calibrated; paper 1.5e-6
noise_beta: 0.5
