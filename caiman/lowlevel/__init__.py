"""Low-level locomotion: the Go2 velocity-tracking task, its PPO training and evaluation."""
