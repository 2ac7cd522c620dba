# Diagnosis rung E5 (reports/diagnosis/README.md): on single_wall under the adopted design, does the
# paper's ordering appear? The paper's claim for the wall tasks: "only CAIMAN and RND-object
# demonstrate notable success, with RND-object showing lower asymptotic performance than CAIMAN".
# Three methods on the same spec, the design E2b and E4c run (L*tanh mean, initial std 0.5, a fixed
# learning rate of 3e-4, no observation normalisation, E4's arena keeping the box in x [-1.0, 6.5],
# y [-3.0, 3.0] m; the arena did not change success in E4 and keeps CAIMAN's arm the training spec
# of E2b's fixed-no-norm, rerun here under its method's label, so the arm is also a second draw of
# E2b's seeds), 3 seeds at the paper's 1500 iterations and evaluation:
#   caiman, cai_kinematic (the prior only, no residual), rnd_object
# Budget: 128 envs, the first reproduction's and E2b's count. E2b left CAIMAN at 0.000 on every seed
# here, so this rung asks first whether a method with a larger bonus (CAI-kinematic's is ~6x
# CAIMAN's in contact, H5) or another bonus (RND-object) learns the wall where CAIMAN does not; the
# same three at 1024 envs follow only if E4c finds CAIMAN learning there.
# Rule, written before the runs ("notable success": mean final success above 0.1, E2b's bar): the
# ordering appears if CAIMAN's mean exceeds RND-object's, RND-object's exceeds 0.1, and
# CAI-kinematic's does not. This is a measurement of the paper's comparison, so nothing is adopted
# from it, whatever it shows.
# Run: caiman sweep experiments/diagnosis/e5-wall-methods.yaml --workers 2 (resumable; ~17 min per run
# with two side by side on the 2-core machine).
description: "Diagnosis E5 - CAIMAN vs CAI-kinematic vs RND-object on single_wall under the adopted design with the arena, 128 envs, 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_wall: 1500
# the adopted choices pinned, so the runs keep their identity whatever the profile adopts next
set:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
groups:
  - tasks: [single_wall]
    methods: [caiman, cai_kinematic, rnd_object]
# 128 envs, the budget of every rung but E4b/E4c, pinned since the `paper` profile took 1024 (issue 24)
profiles:
  paper:
    set: {train.num_envs: 128}
