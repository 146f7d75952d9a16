"""The least-squares AMP discriminator D over 10-frame windows (paper Sec. 3.2, FACTS §6).

Policy windows are s̃_t = [s_{t-7..t}; ŝ_{t+1:t+2}] (8 real + 2 predicted); reference windows
are 10 consecutive frames of one clip. D is trained towards +1 on reference and -1 on policy
windows, with a gradient penalty on reference windows (Peng et al. 2021):

    L_AMP = E_ref[(D(s̄) - 1)^2] + E_pol[(D(s̃) + 1)^2] + (w_gp / 2) E_ref[||∇ D(s̄)||^2]

and gives the style reward r = max(0, 1 - 0.25 (D(s̃) - 1)^2).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.modules import MLP

from shared import amp_state


def style_reward(d: torch.Tensor) -> torch.Tensor:
    """r = max(0, 1 - 0.25 (d - 1)^2): 1 at d = +1 (reference-like), 0 at d <= -1."""
    return torch.clamp(1.0 - 0.25 * (d - 1.0) ** 2, min=0.0)


class AmpDiscriminator(nn.Module):
    """D: window [B, 10, 67] -> score [B]; inputs standardised by fixed reference-frame statistics."""

    def __init__(
        self,
        window: int = 10,
        state_dim: int = amp_state.AMP_DIM,
        hidden_dims: tuple[int, ...] | list[int] = (1024, 512),
        activation: str = "relu",
        frame_mean: torch.Tensor | None = None,
        frame_std: torch.Tensor | None = None,
        features: torch.Tensor | None = None,
    ) -> None:
        """MLP (window x features) -> 1024 -> 512 -> 1; ``frame_mean/std`` [67] are the reference statistics,
        ``features`` [67] bool the parts of s_t D sees (None: all)."""
        super().__init__()
        self.window = window
        self.state_dim = state_dim
        feats = torch.ones(state_dim, dtype=torch.bool) if features is None else torch.as_tensor(features).bool()
        if feats.shape != (state_dim,) or not bool(feats.any()):
            raise ValueError(f"AMP discriminator: features must be a [{state_dim}] bool mask with a True entry")
        self.register_buffer("features", feats)
        # Fixed statistics of the reference data: the policy distribution moves, the reference
        # does not, so D's input scale stays put and no running statistics need syncing across GPUs.
        self.register_buffer("frame_mean", torch.zeros(state_dim) if frame_mean is None else frame_mean.clone().float())
        self.register_buffer("frame_std", torch.ones(state_dim) if frame_std is None else frame_std.clone().float())
        self.mlp = MLP(window * int(feats.sum()), 1, list(hidden_dims), activation)

    def normalize(self, windows: torch.Tensor) -> torch.Tensor:
        """[B, 10, 67] -> standardised [B, 10, F] of the features D sees."""
        return ((windows - self.frame_mean) / self.frame_std)[..., self.features]

    def score(self, normalized: torch.Tensor) -> torch.Tensor:
        """Standardised windows [B, 10, F] -> D [B]."""
        return self.mlp(normalized.flatten(-2)).squeeze(-1)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """Raw windows [B, 10, 67] -> D [B]."""
        self._check(windows)
        return self.score(self.normalize(windows))

    def style_reward(self, windows: torch.Tensor) -> torch.Tensor:
        """Style reward [B] of policy windows [B, 10, 67]."""
        return style_reward(self(windows))

    def loss(
        self,
        reference: torch.Tensor,
        policy: torch.Tensor,
        grad_penalty_coef: float,
        policy_weights: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """L_AMP and its parts: reference [Br, 10, 67], policy [Bp, 10, 67] (detached), weights [Bp] in {0, 1}.

        Returns "loss" (to minimise), "reference_loss", "policy_loss", "grad_penalty",
        "d_reference" and "d_policy" (mean scores) and "accuracy" (share of windows on the right side of 0).
        """
        self._check(reference)
        self._check(policy)
        ref_in = self.normalize(reference).requires_grad_(True)
        d_ref = self.score(ref_in)
        d_pol = self.score(self.normalize(policy))
        ref_loss = (d_ref - 1.0).pow(2).mean()
        pol_err = (d_pol + 1.0).pow(2)
        if policy_weights is None:
            pol_loss = pol_err.mean()
        else:
            pol_loss = (pol_err * policy_weights).sum() / policy_weights.sum().clamp_min(1.0)
        grad = torch.autograd.grad(d_ref.sum(), ref_in, create_graph=True)[0]  # [Br, 10, F]
        grad_penalty = grad.pow(2).flatten(1).sum(dim=1).mean()
        loss = ref_loss + pol_loss + 0.5 * grad_penalty_coef * grad_penalty
        right_pol = (d_pol.detach() < 0).float()
        pol_acc = right_pol.mean() if policy_weights is None else (
            (right_pol * policy_weights).sum() / policy_weights.sum().clamp_min(1.0))
        return {
            "accuracy": 0.5 * ((d_ref.detach() > 0).float().mean() + pol_acc),
            "loss": loss,
            "reference_loss": ref_loss.detach(),
            "policy_loss": pol_loss.detach(),
            "grad_penalty": grad_penalty.detach(),
            "d_reference": d_ref.detach().mean(),
            "d_policy": d_pol.detach().mean(),
        }

    def generator_loss(self, policy: torch.Tensor) -> torch.Tensor:
        """Least-squares generator term E[(D(s̃) - 1)^2]: its gradient moves ŝ towards the reference manifold."""
        self._check(policy)
        return (self(policy) - 1.0).pow(2).mean()

    def _check(self, windows: torch.Tensor) -> None:
        if windows.shape[-2:] != (self.window, self.state_dim):
            raise ValueError(
                f"AMP discriminator: expected windows [B, {self.window}, {self.state_dim}], got {tuple(windows.shape)}"
            )
