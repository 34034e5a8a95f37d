"""The prediction head (face position in the crop) and the quality-aware module (QAM).

Both read tokens (B, N, d), N = n * n in row-major (y, then x) order, and use bias-free MLPs as the
reference does.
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
