# Diagnosis rung E6 (reports/diagnosis/README.md, H5): is CAIMAN's bonus too small because a correct
# dynamics model gives a smaller CAI than the kinematic prior its alpha1 / alpha2 were set with?
# The review measured the simulator's CAI in contact at 0.38x the prior's for the box and 0.25x for
# the cart (rho). The bonus w2 r_CAI = (w2b + max(0, r - alpha1) / alpha2) r grows ~ r^2 / alpha2, so
# a model rho times smaller pays ~rho^2 less. Arms, CAIMAN with E1's action handling (L*tanh mean,
# initial std 0.5) and the paper profile's PPO settings (adopted from E2/E2c: a fixed learning rate of
# 3e-4, no observation normalisation) on single_object (the calibration task) and the cart, 3 seeds,
# the paper budget:
#   control         the method as it is (on single_object: E2's fixed-no-norm arm, not rerun; the
#                   cart with its adopted rolling friction 0.17, registry/tasks/cart.yaml, as every
#                   cart arm here)
#   alpha-rescaled  alpha1 x rho, alpha2 x rho^2: the bonus of a state whose CAI is rho times the
#                   prior's equals the prior's (box rho 0.38: 4.56e-5 / 2.166e-7; cart rho 0.25:
#                   3.0e-5 / 9.375e-8)
#   sigma-0.3       sigma 0.3 m instead of 0.5: r_CAI ~ tr(Cov) / (2 sigma^2) grows (0.5 / 0.3)^2 =
#                   2.8x for every model, a lever on the scale rather than on the weight
# The issue's third arm, "CAI without the dt factor", is not run: the HL reward multiplies every
# term by dt (Isaac Lab's convention), so dropping it for CAI alone is the same as w2 x 5, which the
# alpha-rescaled arm already covers at the right size.
# It counts (H5 confirmed) if an arm raises single_object's mean final success above the control's
# with no seed below 0.4, or reaches 0.5 earlier on every seed; the cart is reported, never used to
# choose (it is one of the paper's comparisons).
# single_object's control is E2's fixed-no-norm arm (reports/diagnosis/e2-lr/, 0.856 mean): its
# specs equal this rung's control field for field, only the variant label differs, and a label does
# not change a run (E5's CAIMAN seed 0 reproduced E2b's fixed-no-norm seed 0 bit for bit), so it is
# not rerun (decided before any E6 result, to spend the CPU time on the arms).
# Run: caiman sweep experiments/diagnosis/e6-cai-scale.yaml --workers 2 (resumable).
description: "Diagnosis E6 - CAI scale for CAIMAN's residual model: alphas rescaled by the measured ratio, or sigma 0.3; single_object (control: E2's fixed-no-norm) and cart, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_object: 1500
  cart: 1500
set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5}
groups:
  - tasks: [cart]
    methods: [caiman]
    variant: tanh-std05
  - tasks: [single_object]
    methods: [caiman]
    variant: alpha-rescaled
    set: {method.alpha1: 4.56e-5, method.alpha2: 2.166e-7}
  - tasks: [cart]
    methods: [caiman]
    variant: alpha-rescaled
    set: {method.alpha1: 3.0e-5, method.alpha2: 9.375e-8}
  - tasks: [single_object, cart]
    methods: [caiman]
    variant: sigma-0.3
    set: {method.sigma: 0.3}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
