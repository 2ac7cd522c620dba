# Diagnosis rung E4 (reports/diagnosis/README.md): with E1's adopted action handling (mean bounded by
# L*tanh, initial std 0.5), does single_wall become learnable for CAIMAN at the paper budget (1500
# iterations, 128 envs, evaluation every 100 iterations over 800 episodes), and does an
# object-out-of-bounds termination (H4: a run-away box) change that? 3 seeds per arm.
#   adopted         E1's fix, episodes end by timeout only
#   adopted-arena   E1's fix, and the object must stay in x [-1.0, 6.5], y [-3.0, 3.0] m: the box holding
#                   the scripted pusher's whole path round the wall (|y| <= 1.7 m) and the target (4.5, 0)
#                   with >= 1.3 m to spare on every side (a method-agnostic choice, not tuned on learning)
# single_wall's CAIMAN-vs-baseline comparison is the paper's; this rung runs CAIMAN alone and asks
# only whether the task is learnable at this budget (E5 compares methods once the design is fixed).
# Run: caiman sweep experiments/diagnosis/e4-wall.yaml --workers 2 (resumable).
description: "Diagnosis E4 - single_wall CAIMAN with E1's action handling, with and without an arena, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_wall: 1500
# PPO as this rung ran it (rsl-rl's adaptive schedule from 1e-3, normalised inputs), pinned when the
# paper profile adopted E2's fixed 3e-4 without normalisation, so its runs keep their identity.
# No arena unless an arm sets one, pinned when the paper profile adopted E10's arena for the wall tasks.
set: {train.action.bound: tanh, train.ppo.init_noise_std: 0.5, train.ppo.schedule: adaptive, train.ppo.learning_rate: 1.0e-3, train.policy.obs_normalization: true, task.arena: null}
groups:
  - tasks: [single_wall]
    methods: [caiman]
    variant: adopted
  - tasks: [single_wall]
    methods: [caiman]
    variant: adopted-arena
    set: {task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}}
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
