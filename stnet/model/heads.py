"""The prediction heads (face position in the crop) and the quality-aware module (QAM).

All read tokens (B, N, d), N = n * n in row-major (y, then x) order, and use bias-free MLPs as the
reference does. Two position heads (``STNetConfig.position_head``): `PositionHead`, the paper's direct
regression from the max over tokens, and `SoftArgmaxHead` (ours, the lite preset's), the expected cell
centre under a softmax over tokens: the max over tokens discards where a token is, so the regression has
to decode the position from the positional encoding mixed into the channels, and it generalised poorly
from the simulated training split (about 11 px validation error in the crop after 10 epochs, against
2.6 px for the visual branch's own peak on a seated speaker).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .config import STNetConfig
from .layers import layer_norm, mlp


class PositionHead(nn.Module):
    """Face position in the search crop: max over tokens, then Linear d -> d -> d -> 2 (ReLU between, no
    biases). (B, N, d) -> (B, 2), (u, v) in crop pixels, regressed directly."""

    def __init__(self, config: STNetConfig) -> None:
        super().__init__()
        d = config.width
        self.mlp = mlp((d, d, d, 2), bias=False)

    def forward(self, tokens: Tensor) -> Tensor:
        return self.mlp(tokens.amax(1))


class SoftArgmaxHead(nn.Module):
    """Face position in the search crop as an expectation over tokens: weights w = softmax over the N
    tokens of MLP(token) (Linear d -> d -> 1, ReLU between, no biases), position = sum_i w_i c_i with c_i
    (N, 2) crop pixels per token, learnt, initialised to the token grid's cell centres `cells`.
    (B, N, d) -> (B, 2), (u, v) in crop pixels."""

    def __init__(self, config: STNetConfig, cells: Tensor) -> None:
        super().__init__()
        d = config.width
        self.score = mlp((d, d, 1), bias=False)
        self.cells = nn.Parameter(cells.detach().clone().float())

    def forward(self, tokens: Tensor) -> Tensor:
        weights = self.score(tokens).squeeze(-1).softmax(-1)  # (B, N)
        return weights @ self.cells


class QualityAwareModule(nn.Module):
    """QAM: f^q = LN(F_v + F_a + f^av), f^q' = max + mean over tokens, q = sigmoid(MLP(f^q')) with MLP
    Linear d -> d -> d/2 -> 1 (ReLU between, no biases). Three (B, N, d) token sets -> (B,) in (0, 1)."""

    def __init__(self, config: STNetConfig, tokens: int) -> None:
        super().__init__()
        d = config.width
        self.norm = layer_norm(config, (tokens, d))
        self.mlp = mlp((d, d, d // 2, 1), bias=False)

    def forward(self, visual: Tensor, audio: Tensor, fused: Tensor) -> Tensor:
        f = self.norm(visual + audio + fused)
        return torch.sigmoid(self.mlp(f.amax(1) + f.mean(1))).squeeze(-1)
