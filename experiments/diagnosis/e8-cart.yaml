# Diagnosis rung E8 (reports/diagnosis/README.md, H7): does the cart's coasting cost the success that
# the paper measures at the episode's end? With rolling_friction 0.03 a cart released at 1 m/s rolls
# 1.67 m (v^2 / (2 rho g), measured in the scene: 1.67 / 0.84 / 0.50 / 0.25 m at 0.03 / 0.06 / 0.1 /
# 0.2), the box (mu 0.4) 0.13 m, while success needs the object within eps_s of the target when the
# episode ends. The paper gives the cart's wheels, not their rolling resistance. Arms, CAIMAN with
# E1's action handling (L*tanh mean, initial std 0.5) on the cart, 3 seeds, the paper budget:
#   tanh-std05    the cart as it was committed then (rolling_friction 0.03, pinned here since the cart
#                 task adopted 0.17 by the coasting rule in registry/tasks/cart.yaml)
#   rolling-0.1   rolling_friction 0.1: a 1 m/s release rolls 0.50 m
# Success "at any step" instead of at the episode's end is not an arm: the paper defines success at
# the episode's end, and the evaluation's final distance is logged (eval/final_distance) to read
# how far the cart overshoots.
# It counts (H7 confirmed) if rolling-0.1 raises the mean final success by >= 0.2 with every seed
# above its control's; the verdict decides whether a coasting rule (method-agnostic, e.g. from the
# scripted pusher's success as in E3) is needed for the cart, never the value from this comparison.
# Run: caiman sweep experiments/diagnosis/e8-cart.yaml --workers 2 (resumable).
description: "Diagnosis E8 - the cart's coasting: rolling friction 0.03 vs 0.1 for CAIMAN, 3 seeds."
seeds: [0, 1, 2]
iterations:
  cart: 1500
# PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned when the
# paper profile adopted E2's fixed 3e-4 without normalisation, so its runs keep their identity.
set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5, train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true}
groups:
  - tasks: [cart]
    methods: [caiman]
    variant: tanh-std05
    set: {task.object.rolling_friction: 0.03}
  - tasks: [cart]
    methods: [caiman]
    variant: rolling-0.1
    set: {task.object.rolling_friction: 0.1}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
