# Diagnosis rung E10 (reports/diagnosis/README.md): does E4's arena decide single_wall at 1024 envs?
# Every wall run of the ladder under the adopted design had the arena (E2b, E4c, E5), while the
# `paper` profile does not adopt it (E4 at 128 envs: zeros with and without), so the rerun's wall runs
# (paper-fig4, 1024 envs) are the adopted design without the arena, a spec no rung ran. Two arms,
# 3 seeds each, for every method the wall claims name (CAIMAN, RND-object, CAI-kinematic):
#   no arena   paper-fig4's single_wall runs themselves (the rerun, issue 24)
#   arena      E4's arena (object kept in x [-1.0, 6.5], y [-3.0, 3.0] m) on the same spec: for
#              CAIMAN E4c's runs (the same spec, 0.000 / 0.873 / 0.000), for the other two this file
# Rule, written on 2026-12-24 06:40 UTC before any run of this file, with the rerun's CAI-kinematic
# seeds 0, 1 finished without the arena (0.000 / 0.000) and its CAIMAN seeds 0, 1 at iteration ~700
# of 1500 at 0.000: the arena is adopted for the wall tasks if its arm's mean final success exceeds
# the no-arena arm's by more than 0.1 for at least two of the three methods and falls below it by
# more than 0.1 for none. Each method is compared with itself, not with the others, so the rule does
# not choose between methods; if it adopts, every wall run of the rerun is made again with the arena.
# Run: caiman sweep experiments/diagnosis/e10-wall-arena-1024.yaml --workers 2 (resumable; ~42 min
# per run with two side by side on one thread each, on the 2-core machine of 2026-12-24).
description: "Diagnosis E10 - RND-object and CAI-kinematic on single_wall at 1024 envs with E4's arena (the arena arm; CAIMAN's is E4c), 3 seeds."
seeds: [0, 1, 2]
iterations:
  single_wall: 1500
# the adopted choices pinned, so the runs keep their identity whatever the profile adopts next
set:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
  task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
profiles:
  paper:
    set: {train.num_envs: 1024}
groups:
  - tasks: [single_wall]
    methods: [rnd_object, cai_kinematic]
