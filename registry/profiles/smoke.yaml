# Tiny budgets for the demo and CI: every code path runs (training, dynamics updates, evaluation,
# checkpoints) but nothing is expected to learn.
description: Tiny budget for the demo and CI; exercises every code path, learns nothing.
seeds: [0]
iterations: 6
set:
  train.num_envs: 16
  train.eval_interval: 3
  train.eval_episodes: 16
  train.eval_num_envs: 16
  train.checkpoint_interval: 3
  train.ppo.num_mini_batches: 2
  train.dynamics.batch_size: 128
  train.dynamics.warmup_transitions: 128
  train.dynamics.buffer_size: 4096
