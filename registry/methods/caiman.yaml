# CAIMAN: CAI bonus from a kinematic prior plus a learned residual, f = f_kin + f_res.
#
# Table II coefficients: w2b = 40, w3 = -5e-3, alpha1 = 12e-5, alpha2 = 1.5e-6; w1 comes from the task.
#
# sigma (not in the paper): alpha1 and alpha2 are absolute CAI values set for Isaac Sim's scales.
# For a small spread of the predicted means r_CAI ~ tr(Cov_k mu_k) / (2 sigma^2) (DESIGN.md). In
# contact the prior moves the box by dt * (a . d) with a . d uniform over +-0.3 m/s, so
# tr(Cov) ~ 0.2^2 * 0.6^2 / 12 = 1.2e-3 m^2 and r_CAI ~ 6e-4 / sigma^2 (measured with the prior:
# 2.3e-4 at sigma 1.6, 2.35e-3 at 0.5, 0.185 at 0.05). The bonus w2 * r grows like r^2 / alpha2 once
# r > alpha1, so sigma sets how strongly contact pays:
#   sigma 1.6: in-contact CAI ~2 alpha1, w2 ~ 110, bonus ~0.03 per step, below the action-rate
#              penalty of a random policy (~0.01-0.02): single_object at 128 envs, seed 0, stayed at
#              0.00 success up to iteration 400 (eval every 100 over 800 episodes);
#   sigma 0.5: in-contact CAI ~20 alpha1, w2 ~ 1.6e3, bonus ~3.7 per step against w1 = 15 for being at
#              the target: the same run reached 0.05 / 0.04 / 0.20 / 0.48 at iterations 100-400;
#   sigma 0.05: w2 ~ 1e5, a bonus of ~1.8e4 per step that drowns the task reward (DESIGN.md).
# So sigma = 0.5 m keeps alpha1 as "CAI above which influence is rewarded more" (any real push is
# above it, no push is below it) and alpha2 as the rate, with the task reward still dominant at the
# goal. Provisional: `caiman tune` calibrates sigma, alpha1, alpha2, w2b and eps_p (issue 6).
# eps_p = 0.75 m: the largest robot-box centre distance at which they can touch (~0.77 m, corner to corner).
description: Kinematic prior + learned residual dynamics (the paper's method).
label: CAIMAN
bonus: cai
dynamics: residual
K: 64
action_deviation: [0.3, 0.3, 0.4]
sigma: 0.5
eps_p: 0.75
w1: null
w2b: 40.0
w3: -5.0e-3
alpha1: 12.0e-5
alpha2: 1.5e-6
noise_beta: 0.5
