# The paper's budget on a CUDA GPU: the `paper` profile's iterations, evaluation (every 100 iterations
# over 800 episodes) and physics (dt 0.01, 20 substeps per HL step), with 4096 envs on MuJoCo Warp.
# The paper trains "thousands" of parallel envs on a GPU and gives no number; 4096 is Isaac Lab's
# default for its locomotion and navigation tasks. 4096 envs x 10 HL steps = 40 960 samples per
# iteration (32x the `paper` profile's 128 envs); PPO keeps its 4 minibatches and 5 epochs, so a
# minibatch holds 10 240 samples. Evaluation runs 800 episodes on 800 envs at once.
#
# What it needs: a CUDA GPU, the warp extra (`pip install -e .[warp]`: warp-lang and mujoco-warp) and
# either robot (the planar base, or the Go2 under its committed low-level policy). Without a GPU every command that
# resolves this profile stops with one line naming train.device. The CUDA path has not been run on
# a GPU yet (no GPU where it was written): the CPU device runs the same code and is parity-tested
# against the C backend (tests/test_warp_parity.py, tests/test_warp_training.py, tests/test_warp_go2.py).
#
# The HL action handling and PPO settings are the `paper` profile's (mean bounded by L*tanh, initial
# std 0.5, a fixed learning rate of 3e-4, no observation normalisation; adopted from diagnosis rungs
# E1-E1c and E2/E2c, the reasons in registry/profiles/paper.yaml).
description: >-
  The paper's iterations, evaluation and physics with 4096 envs on MuJoCo Warp on a CUDA GPU (needs
  the warp extra and a GPU; why: registry/profiles/paper-gpu.yaml).
set:
  train.num_envs: 4096
  train.eval_num_envs: 800
  train.backend: warp
  train.device: cuda
# The design choices this profile adopts (the comments above): beneath an experiment's own `set`,
# so a diagnosis arm that sets one of these fields keeps its value.
defaults:
  train.action.bound: tanh
  train.ppo.init_noise_std: 0.5
  train.ppo.schedule: fixed
  train.ppo.learning_rate: 3.0e-4
  train.policy.obs_normalization: false
# the wall tasks' arena, as `paper` adopted it (diagnosis E10; the reasons: registry/profiles/paper.yaml)
task_defaults:
  single_wall:
    task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}
  multi_wall:
    task.arena: {x: [0.0, 7.0], y: [-3.5, 3.5]}
  single_wall_random_target:
    task.arena: {x: [0.0, 6.5], y: [-3.5, 3.5]}
