"""The rollout targets of the 2-step future-state prediction ŝ_{t+1:t+2}, and their mask.

Used by train's L_pred (stages/train/algorithms/prediction_loss.py) and by distill_eval's auxiliary
prediction loss of the student (stages/distill_eval/dagger.py), so both train the head on one target.

Targets: s_{t+k} for k = 1..H is the AMP state reached by step t+k-1, i.e. the env's
``extras["amp_terminal"]`` of that step (for a resetting env that is the terminal state of the
ending episode, not the state after reset).

Mask: with d the rollout's done flags (d_t = 1 when step t ended an episode), frame k of sample t
(k = 1..H) is valid iff no episode ended *before* the step t+k-1 that produced it and that step
lies inside the rollout:

    m_{t,k} = (1 - sign(sum_{j=0}^{k-2} d_{t+j})) * [t + k - 1 < T]

i.e. ``1 - sign(cumsum(done))`` over the dones preceding each frame. The terminal frame of an
episode (a real state of that episode, reached by the policy's own action) is kept; every frame
after the episode end is masked. ``mask_terminal_frame=True`` uses the inclusive sum
(j up to k-1) and so also drops the terminal frame.
"""

from __future__ import annotations

import torch


def prediction_targets(
    next_states: torch.Tensor, dones: torch.Tensor, horizon: int = 2, mask_terminal_frame: bool = False
) -> tuple[torch.Tensor, torch.Tensor]:
    """next_states [T, N, D] (amp_terminal per step), dones [T, N] -> targets [T, N, H, D], mask [T, N, H]."""
    steps, num_envs, dim = next_states.shape
    dones = dones.reshape(steps, num_envs).float()
    pad = horizon - 1
    # Steps past the rollout end have no data: zero states, and they are masked by `available`.
    states = torch.cat([next_states, next_states.new_zeros(pad, num_envs, dim)], dim=0)
    padded_dones = torch.cat([dones, dones.new_ones(pad, num_envs)], dim=0)
    targets = torch.stack([states[k : k + steps] for k in range(horizon)], dim=2)  # [T, N, H, D]

    # d_seq[t, k]: the done flag that invalidates frame k of sample t.
    if mask_terminal_frame:
        d_seq = torch.stack([padded_dones[k : k + steps] for k in range(horizon)], dim=2)
    else:
        shifted = [dones.new_zeros(steps, num_envs)] + [padded_dones[k : k + steps] for k in range(horizon - 1)]
        d_seq = torch.stack(shifted, dim=2)
    mask = 1.0 - torch.sign(torch.cumsum(d_seq, dim=2))
    t = torch.arange(steps, device=next_states.device).view(steps, 1, 1)
    k = torch.arange(horizon, device=next_states.device).view(1, 1, horizon)
    available = (t + k < steps).float()
    return targets, mask * available
