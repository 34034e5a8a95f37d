"""Building blocks shared by the branches and heads: MLPs, the switchable LayerNorm, the initialisation."""

from __future__ import annotations

import itertools

from torch import nn

from .config import STNetConfig


def mlp(widths: tuple[int, ...], *, bias: bool, last_relu: bool = False) -> nn.Sequential:
    """Linear widths[0] -> widths[1] -> ..., ReLU between the layers (and after the last if ``last_relu``)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(widths)):
        layers.append(nn.Linear(a, b, bias=bias))
        if last_relu or i < len(widths) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def layer_norm(config: STNetConfig, whole_shape: tuple[int, ...]) -> nn.LayerNorm:
    """The LayerNorm of ``config.layernorm`` (whole-block as the reference code, or per token so that any
    map size works; docs/decisions.md, D8): over ``whole_shape`` (a sample's whole block, elementwise affine of
    that shape) when ``config.layernorm == "whole"``, else over the d channels of each token."""
    shape = whole_shape if config.layernorm == "whole" else (config.width,)
    return nn.LayerNorm(shape, eps=config.ln_eps)


def init_weights(model: nn.Module) -> None:
    """The reference's initialisation: Xavier-uniform Conv2d / Linear weights, zero biases, BN 1 / 0."""
    for m in model.modules():
        if isinstance(m, nn.Conv2d | nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
