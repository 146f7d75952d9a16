"""Stage train: ParkourFormer and its baselines trained by joint PPO + AMP + future prediction on the G1 env."""
