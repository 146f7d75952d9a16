"""Stage train: ParkourFormer and its baselines trained by joint PPO + AMP + future prediction on the G1 env."""

import os

# MuJoCo's batch threads and torch's OpenMP threads share 2 cores: spinning OpenMP workers
# would starve the physics between torch ops. Must be set before torch loads; the user's
# own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
