"""Movement primitives over a phase variable (thesis 3.2.6, eq. 3.7).

A trajectory of D degrees of freedom is ``r(phi) = H(phi) w``: B normalised
Gaussian basis functions of the phase phi in [0, 1], weighted per DoF by
w in R^{B x D}. The control model predicts w (and phi) at every step; evaluating
the primitive at the next phase gives the next joint targets.
"""

from __future__ import annotations

import torch


def basis_centres(n_basis: int, margin: float = 0.1) -> torch.Tensor:
    """Centres spread over [-margin, 1 + margin]: the last action of a sub-task sits at
    phase T/(T-1), a little past 1, and the ends need support too."""
    return torch.linspace(-margin, 1.0 + margin, n_basis)


def basis(phase: torch.Tensor, centres: torch.Tensor, width: float | None = None) -> torch.Tensor:
    """H(phi): (..., B) normalised Gaussian activations for phases of any shape (...)."""
    if width is None:
        width = float(centres[1] - centres[0]) if len(centres) > 1 else 1.0
    z = (phase.unsqueeze(-1) - centres) / width  # (..., B)
    # Far from a centre exp(-z^2/2) underflows into float32's subnormal range, where
    # CPU arithmetic is ~100x slower (measured: a training step 145 ms -> 16 ms);
    # cut it at exp(-30) ~ 1e-13, which the normalisation makes irrelevant.
    act = torch.exp(-0.5 * (z * z).clamp(max=60.0))
    return act / act.sum(dim=-1, keepdim=True)


def evaluate(phase: torch.Tensor, weights: torch.Tensor, centres: torch.Tensor, width: float | None = None) -> torch.Tensor:
    """r(phi) for weights (N, B, D) and phases (N,) or (N, K): returns (N, D) or (N, K, D)."""
    h = basis(phase, centres, width)  # (N, B) or (N, K, B)
    if h.dim() == 2:
        return torch.einsum("nb,nbd->nd", h, weights)
    return torch.einsum("nkb,nbd->nkd", h, weights)
