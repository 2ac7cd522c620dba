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
# Everything else is the `paper` profile's (`extends: paper`): its iterations, its adopted design
# choices (`defaults`: the HL mean bounded by L*tanh with initial std 0.5, a fixed PPO learning rate
# of 3e-4, no observation normalisation; `task_defaults`: the wall tasks' arenas) and its `set`,
# whose num_envs this profile's own `set` replaces. The reasons: registry/profiles/paper.yaml.
extends: paper
description: >-
  The paper's iterations, evaluation and physics with 4096 envs on MuJoCo Warp on a CUDA GPU (needs
  the warp extra and a GPU; why: registry/profiles/paper-gpu.yaml).
set:
  train.num_envs: 4096
  train.eval_num_envs: 800
  train.backend: warp
  train.device: cuda
