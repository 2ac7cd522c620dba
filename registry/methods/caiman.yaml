# CAIMAN: CAI bonus from a kinematic prior plus a learned residual, f = f_kin + f_res.
#
# Table II coefficients: w2b = 40, w3 = -5e-3, alpha1 = 12e-5, alpha2 = 1.5e-6; w1 comes from the task.
#
# sigma (not in the paper): alpha1 and alpha2 are absolute CAI values set for Isaac Sim's scales.
# For a small spread of the predicted means r_CAI ~ tr(Cov_k mu_k) / (2 sigma^2) (DESIGN.md). In
# contact the prior moves the box by dt * (a . d) with a . d uniform over +-0.3 m/s, so
# tr(Cov) ~ 0.2^2 * 0.6^2 / 12 = 1.2e-3 m^2 and r_CAI ~ 6e-4 / sigma^2. sigma = 1.6 m puts typical
# in-contact CAI (~1.9e-4 measured while planning) just above alpha1, so w2 rises above w2b during
# real pushes and stays at w2b elsewhere, which is what alpha1 means in the paper. With a small
# sigma (0.05) the same alpha1/alpha2 make w2 ~ 1e5 and drown the task reward.
# eps_p = 0.75 m: the largest robot-box centre distance at which they can touch (~0.77 m, corner to corner).
description: Kinematic prior + learned residual dynamics (the paper's method).
label: CAIMAN
bonus: cai
dynamics: residual
K: 64
action_deviation: [0.3, 0.3, 0.4]
sigma: 1.6
eps_p: 0.75
w1: null
w2b: 40.0
w3: -5.0e-3
alpha1: 12.0e-5
alpha2: 1.5e-6
noise_beta: 0.5
