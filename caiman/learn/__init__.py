"""Learning components: object dynamics (kinematic prior, learned and residual MLPs, online training),
the CAI bonus and its adaptive weight, and colored action noise for rsl-rl's PPO."""
