# Go2 low-level locomotion: velocity tracking on flat ground, trained with rsl-rl PPO.
# The paper trains its LL "following rudin2022" (legged_gym) in Isaac Sim; values come from
# legged_gym's LeggedRobotCfg (leggedrobotics/legged_gym), unitree_rl_gym's GO2RoughCfg, Isaac Lab's
# UnitreeGo2Rough/FlatEnvCfg and mjlab's velocity task (src/mjlab/tasks/velocity/), as noted per line.
robot: go2
description: Go2 velocity tracking (paper Table I LL observation), legged_gym / Isaac Lab reward terms.
seed: 0

timing:
  control_dt: 0.02      # paper: LL control interval 0.02 s; legged_gym dt 0.005 x decimation 4
  physics_dt: 0.005     # legged_gym, Isaac Lab, mjlab (200 Hz); caiman/sim/go2.py SOLVER
  episode_s: 20.0       # legged_gym episode_length_s, Isaac Lab, mjlab

control:
  kp: 25.0              # Isaac Lab UNITREE_GO2_CFG (caiman/sim/go2.py KP); unitree_rl_gym 20
  kd: 0.5               # Isaac Lab, unitree_rl_gym
  action_scale: 0.25    # unitree_rl_gym GO2RoughCfg, Isaac Lab Go2 (joint_pos.scale 0.25)
  action_clip: 100.0    # legged_gym normalization.clip_actions
  nominal: holding      # ours: at kp 25 the bare standing angles sag (go2.py), holding_ctrl stands

commands:
  # The HL's command limits (caiman/spec.py CommandLimits: 1.0, 0.6, 1.2), so that every HL command
  # lies in the LL's training range; legged_gym and Isaac Lab use +-1 on all three.
  vx: [-1.0, 1.0]
  vy: [-0.6, 0.6]
  wz: [-1.2, 1.2]
  resample_s: [3.0, 8.0]  # mjlab resampling_time_range (legged_gym: 10 s); the HL changes it every 0.2 s
  standing_fraction: 0.1  # mjlab rel_standing_envs 0.1 (Isaac Lab 0.02)
  zero_below: 0.2         # legged_gym _resample_commands: "set small commands to zero"

rewards:
  # Per-step reward = control_dt * sum(weight * term), as legged_gym (scales *= dt) and Isaac Lab.
  weights:
    track_lin_vel_xy_exp: 1.5    # Isaac Lab Go2 (legged_gym tracking_lin_vel 1.0)
    track_ang_vel_z_exp: 0.75    # Isaac Lab Go2 (legged_gym tracking_ang_vel 0.5)
    lin_vel_z_l2: -2.0           # legged_gym lin_vel_z, Isaac Lab
    ang_vel_xy_l2: -0.05         # legged_gym ang_vel_xy, Isaac Lab
    flat_orientation_l2: -2.5    # Isaac Lab UnitreeGo2FlatEnvCfg (legged_gym orientation 0)
    joint_torques_l2: -2.0e-4    # unitree_rl_gym GO2 torques, Isaac Lab Go2 dof_torques_l2
    joint_acc_l2: -2.5e-7        # legged_gym dof_acc, Isaac Lab
    action_rate_l2: -0.01        # legged_gym action_rate, Isaac Lab
    joint_pos_limits: -10.0      # unitree_rl_gym GO2 dof_pos_limits (soft limit 0.9)
    feet_air_time: 0.25          # Isaac Lab UnitreeGo2FlatEnvCfg (legged_gym 1.0), threshold 0.5 s
    base_height_l2: 0.0          # legged_gym base_height (off); unitree_rl_gym target 0.25
    stand_still: 0.0             # legged_gym stand_still (off)
    termination: 0.0             # legged_gym termination (off): a fall already ends the positive rewards
  tracking_sigma: 0.25           # legged_gym tracking_sigma; Isaac Lab / mjlab std sqrt(0.25)
  air_time_threshold: 0.5        # legged_gym feet_air_time, Isaac Lab threshold 0.5
  base_height_target: 0.28       # ours: caiman/sim/go2.py standing_height 0.287 m
  soft_joint_limit: 0.9          # unitree_rl_gym GO2 soft_dof_pos_limit
  # legged_gym only_positive_rewards ("avoids early termination problems"): without it the early,
  # negative per-step total made falling pay; measured here (forward commands, 64 envs, 40 it):
  # the policy learnt to lunge and fall. Isaac Lab and mjlab do not clip.
  only_positive: true

randomization:
  friction: [0.5, 1.25]     # legged_gym friction_range (foot and ground alike)
  added_mass: [-1.0, 3.0]   # Isaac Lab Go2 add_base_mass (legged_gym [-1, 1], off by default)
  pd_scale: [0.9, 1.1]      # motor strength 0.9-1.1 as in walk-these-ways style legged_gym forks
  push_interval_s: [15.0, 15.0]  # legged_gym push_interval_s 15 (Isaac Lab 10-15 s)
  push_velocity: 1.0        # legged_gym max_push_vel_xy (sets the base's world vx, vy)

noise:                      # legged_gym noise_scales at noise_level 1 (uniform +-scale)
  lin_vel: 0.1
  ang_vel: 0.2
  gravity: 0.05
  joint_pos: 0.01
  joint_vel: 1.5

termination:
  trunk_contact: true       # legged_gym terminate_after_contacts_on ["base"], Isaac Lab base_contact
  max_tilt: 1.2217          # mjlab fell_over: bad_orientation limit 70 deg
  min_base_height: 0.12     # ours: the trunk's underside is 0.23 m below a standing base; 0.12 m is lying

train:
  num_envs: 1024            # a Go1 joystick policy has been reported to learn with 1024 envs x 24 steps x 600 it (mujoco.batch)
  steps_per_iteration: 24   # legged_gym num_steps_per_env, mjlab Go2
  iterations: 1500          # legged_gym max_iterations
  checkpoint_interval: 50   # legged_gym save_interval
  eval_episodes: 128
  random_episode_start: true
  ppo:                      # legged_gym LeggedRobotCfgPPO.algorithm = mjlab Go2 rl_cfg
    learning_rate: 1.0e-3
    num_learning_epochs: 5
    num_mini_batches: 4
    clip_param: 0.2
    gamma: 0.99
    lam: 0.95
    value_loss_coef: 1.0
    entropy_coef: 0.01
    max_grad_norm: 1.0
    desired_kl: 0.01
    schedule: adaptive
    init_noise_std: 1.0
  # legged_gym's flat-ground configs (AnymalCFlatCfgPPO, A1/Go2 flat forks) use [128, 64, 32]; its
  # rough-terrain default is [512, 256, 128]. Measured here at 1024 envs, 2 threads: the PPO update
  # takes 2.5 s per iteration with [512, 256, 128] and 0.7 s with [128, 64, 32] (collection 1.1 s),
  # i.e. 107 vs 45 min for 1500 iterations, and the HL env runs this net 10 times per 0.2 s step.
  policy:
    actor_hidden_dims: [128, 64, 32]
    critic_hidden_dims: [128, 64, 32]
    activation: elu

# A profile other than default registers its policy as lowlevel-go2-<profile> (never lowlevel-go2,
# which a Go2 HL run loads) and reports it in reports/lowlevel-go2-<profile> (caiman/lowlevel_spec.py
# lowlevel_model_name, caiman/lowlevel/report.py default_report_folder).
profiles:
  smoke:
    description: Tiny budget for tests and CI; every code path runs, a gait is not expected.
    set:
      train.num_envs: 32
      train.iterations: 30
      train.checkpoint_interval: 10
      train.eval_episodes: 16
