# The paper's budget: 10 HL steps per iteration, evaluation every 100 iterations over 800 episodes.
# Iteration counts per task come from each experiment (Fig. 4: 1500 / 1500 / 2000).
description: The paper's budget (Fig. 4); num_envs chosen for a 2-core machine.
set:
  # Not given in the paper. 128 envs keep one 1500-iteration run near a quarter of an hour on
  # 2 cores (DESIGN.md: ~12 min at N = 128, one thread) while CAI-kinematic still learned there.
  train.num_envs: 128
