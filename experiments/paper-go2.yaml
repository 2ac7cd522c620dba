# The paper's hierarchy end to end (issue 24): the HL policy commands the Unitree Go2 through the
# committed LL velocity-tracking policy (reports/lowlevel-go2/policy.pt, 50 Hz inside each 0.2 s HL
# step) instead of the planar base, on single_object, CAIMAN and the best baseline, 3 seeds.
# Best baseline: RND-object, the highest single_object mean under the adopted design in the
# diagnosis (E2c: 0.951 / 0.966 / 0.968, mean 0.962; CAI-kinematic 0.958 in E9), chosen before any
# run of this experiment or of the rerun's comparison.
# Budget: the `paper` profile's iterations and evaluation with 128 envs, the count at which every
# CAIMAN seed learned single_object on the planar base (E2, 0.797 / 0.934 / 0.838). The Go2 HL env
# steps at 0.12x the planar base's rate (`caiman bench robot --num-envs 128`: 761 / 719 HL steps/s
# against 6126 / 5875, two runs beside two trainings on the 2-core machine), and the evaluations
# (800 episodes of 100 HL steps every 100 iterations) step the env too, so a run costs ~1.3 h on one
# core (estimated from those rates; the planar run ~15 min). On the faster 2-core machine of
# 2026-12-24: 985 against 8004 HL steps/s at 128 envs (0.123x, one run beside two trainings), ~1 h
# per run (estimated the same way; not yet measured by a run).
# Run (the committed LL policy, from a clean clone):
#   CAIMAN_LOWLEVEL_POLICY=reports/lowlevel-go2/policy.pt caiman sweep paper-go2 --workers 2
description: The paper's hierarchy with the Go2 low level - CAIMAN and RND-object on single_object, 128 envs, 3 seeds.
seeds: [0, 1, 2]
iterations:
  single_object: 1500
set:
  task.robot: go2
groups:
  - tasks: [single_object]
    methods: [caiman, rnd_object]
profiles:
  paper:
    set: {train.num_envs: 128}
