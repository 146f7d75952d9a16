"""L_pred, the masked 2-step future-state loss (paper Eq. pred_loss).

The targets and their mask (``prediction_targets``) live in shared/future_targets.py.
"""

from __future__ import annotations

import torch

from shared.future_targets import prediction_targets  # noqa: F401  (re-exported: train's API)


def advantage_weights(advantages: torch.Tensor, negative_weight: float) -> torch.Tensor:
    """Per-sample c2 multiplier [B]: ``negative_weight`` where A < 0, else 1.0."""
    adv = advantages.reshape(-1)
    return torch.where(adv < 0, torch.full_like(adv, negative_weight), torch.ones_like(adv))


def prediction_loss(
    predicted: torch.Tensor,
    targets: torch.Tensor,
    mask: torch.Tensor,
    advantages: torch.Tensor,
    negative_weight: float,
    scale: torch.Tensor | None = None,
) -> torch.Tensor:
    """L_pred = (1/|M|) sum_i w_i sum_k m_ik ||(ŝ_ik - s_ik) / sigma||^2 with |M| = sum m_ik.

    predicted, targets [B, H, D]; mask [B, H]; advantages [B] or [B, 1]; ``scale`` sigma [D] (the
    reference std per feature, so that c2 weighs every feature alike; None: unscaled).
    """
    if predicted.shape != targets.shape:
        raise ValueError(f"prediction loss: predicted {tuple(predicted.shape)} vs targets {tuple(targets.shape)}")
    weights = advantage_weights(advantages, negative_weight).unsqueeze(-1)  # [B, 1]
    err = predicted - targets
    if scale is not None:
        err = err / scale
    squared = err.pow(2).sum(dim=-1)  # [B, H]
    return (weights * mask * squared).sum() / mask.sum().clamp_min(1.0)


def hold_invalid_frames(newest: torch.Tensor, future: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Real future frames [B, H, D] with every masked frame replaced by the last valid one.

    For models without a prediction head the discriminator's two extra frames are real rollout
    states; past an episode end (or the rollout end) there is none, so the last valid state of the
    same episode is repeated (``newest`` [B, D] = s_t when even frame 1 is missing).
    """
    frames = []
    last = newest
    for k in range(future.shape[1]):
        valid = mask[:, k : k + 1] > 0
        last = torch.where(valid, future[:, k], last)
        frames.append(last)
    return torch.stack(frames, dim=1)
