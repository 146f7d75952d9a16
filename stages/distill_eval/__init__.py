"""Stages evaluate, distill and distill_eval: the evaluation harness and teacher-to-student distillation."""

import os

# As stages/train: MuJoCo's batch threads and the distill stage's torch OpenMP threads share 2 cores,
# and spinning OpenMP workers would starve the physics between torch ops. Must be set before torch
# loads; the user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
