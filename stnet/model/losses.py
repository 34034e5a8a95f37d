"""Training losses and labels: the STNet loss with its QAM label (paper eq. for L^QAM) and the GCFNet
pseudo-label.

All positions and sizes are crop pixels (0-based, (u, v) = (column, row)).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor
from torch.nn.functional import mse_loss


def qam_label(position: Tensor, target: Tensor, *, xi: float = 2.0, kappa: float = 0.05) -> Tensor:
    """L^QAM = xi / (exp(kappa * e) + 1), e = ||position - target|| in pixels, from the detached position:
    1 at e = 0, 0.975 at 1 px, 0.755 at 10 px. position, target (B, 2) -> (B,)."""
    error = torch.linalg.vector_norm(position.detach() - target, dim=-1)
    return xi / (torch.exp(kappa * error) + 1)


class STNetLoss(NamedTuple):
    """total = position + quality (all scalars)."""

    total: Tensor
    position: Tensor
    quality: Tensor


def stnet_loss(position: Tensor, quality: Tensor, target: Tensor) -> STNetLoss:
    """MSE(position, target) + MSE(quality, L^QAM), unweighted, each a mean over its elements.

    position (B, 2) and quality (B,) as `STNet` returns them, target (B, 2) the face centre in the crop.
    No gradient flows through the label (the position error is detached).
    """
    loss_position = mse_loss(position, target)
    loss_quality = mse_loss(quality, qam_label(position, target))
    return STNetLoss(loss_position + loss_quality, loss_position, loss_quality)


def gcf_pseudo_label(center: Tensor, size: Tensor, cells: Tensor, *, iota: float = 2.5, lam: float = 0.5) -> Tensor:
    """The GCFNet label L^GCF: a peak-1 Gaussian on the face, binarised at ``lam``.

    N(x, y) = exp(-((x - u)^2 / sigma_x^2 + (y - v)^2 / sigma_y^2) / 2) with sigma = (w, h) / iota (standard
    deviations), evaluated at the output cells' centres; the label is 1 where N >= lam, else 0: an ellipse
    of semi-axes sqrt(2 ln(1/lam)) * sigma, 0.47 w x 0.47 h with the defaults.

    center: (B, 2) face centre (u, v); size: (B, 2) face (w, h); cells: (n,) the crop coordinate of each
    output cell per axis (`AudioBackbone.cell_centers`). Returns (B, n, n) [row = y, col = x], the
    dtype of ``center``.
    """
    cells = cells.to(center)
    sigma = size.to(center) / iota
    dx = (cells[None, :] - center[:, :1]) / sigma[:, :1]  # (B, n)
    dy = (cells[None, :] - center[:, 1:]) / sigma[:, 1:]
    gauss = torch.exp(-0.5 * (dy[:, :, None] ** 2 + dx[:, None, :] ** 2))
    return (gauss >= lam).to(center.dtype)
