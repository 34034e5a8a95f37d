"""The audio branch: AlexNetV1_au over the vgGCF maps, the STNet audio head, and GCFNet.

Input: the raw vgGCF maps (B, m2, G, G) over the search crop (m2 = ``config.gcf_maps``, G =
``config.gcf_size``: 3 maps of 40 x 40, [map, row = y, col = x]), as the GCF code produces them. The
branch normalises them, (G - low) / (high - low) with ``config.gcf_range`` (the reference's
(G + 0.01) / 0.51), and resizes them to ``config.audio_size`` (nearest neighbour). conv6's kernel is the
side of the template features (6 for a 127 template), so the audio map has the size of the visual
correlation map of a search image of the same side (35 x 35 for 400).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .config import STNetConfig
from .layers import init_weights, mlp
from .visual import ALEXNET, alexnet, resize_image, template_cells


class AudioBackbone(nn.Module):
    """Normalisation + nearest resize + AlexNetV1_au: raw maps (B, m2, G, G) -> (B, C, n, n)."""

    def __init__(self, config: STNetConfig) -> None:
        super().__init__()
        self.config = config
        self.net = alexnet(config, in_channels=config.gcf_maps, audio=True)
        self.geometry = ALEXNET.then(template_cells(config))
        self.cells = self.geometry.cells(config.audio_size)
        if self.cells < 1:
            raise ValueError(f"STNetConfig.audio_size = {config.audio_size}: too small for the audio CNN")

    def forward(self, gcf: Tensor) -> Tensor:
        c = self.config
        expected = (c.gcf_maps, c.gcf_size, c.gcf_size)
        if gcf.dim() != 4 or tuple(gcf.shape[1:]) != expected:
            raise ValueError(f"gcf: expected shape (B, {', '.join(map(str, expected))}), got {tuple(gcf.shape)}")
        low, high = c.gcf_range
        x = (gcf.to(self.net.conv1[0].weight.dtype) - low) / (high - low)
        return self.net(resize_image(x, c.audio_size))

    def cell_centers(self) -> Tensor:
        """(n,) crop-pixel coordinate of each output cell's receptive-field centre, per axis.

        Output cell i -> audio-input pixel stride * i + offset -> GCF grid index (nearest resize)
        -> crop pixel: the GCF grid spans [0, crop_size] of the crop with ``gcf_size`` points, ends
        inclusive (the reference's linspace grid, ``avgeom.box_grid``).
        """
        c, g = self.config, self.geometry
        i = torch.arange(self.cells, dtype=torch.float64)
        r = c.gcf_size / c.audio_size
        grid = (g.stride * i + g.offset + 0.5) * r - 0.5
        return grid * c.crop_size / (c.gcf_size - 1)


def _per_location(head: nn.Module, x: Tensor) -> Tensor:
    """Apply a token-wise head to a map (B, C, n, n): channels last, head, channels first."""
    return head(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


class AudioBranch(nn.Module):
    """STNet's audio embedding f^a (B, C, n, n): the backbone, then (``audio_head = "fc"``, the reference
    code's, compatible with its weights; docs/decisions.md, D4) one Linear(C, C) with bias + ReLU at every
    location, or (``"none"``, the paper's text) the backbone output itself."""

    def __init__(self, config: STNetConfig) -> None:
        super().__init__()
        self.backbone = AudioBackbone(config)
        d = config.width
        self.head = mlp((d, d), bias=True, last_relu=True) if config.audio_head == "fc" else None

    def forward(self, gcf: Tensor) -> Tensor:
        x = self.backbone(gcf)
        return x if self.head is None else _per_location(self.head, x)


class GCFNet(nn.Module):
    """GCFNet, the audio pre-training network: backbone, a token-wise MLP, mean over channels.

    ``config.gcf_head`` (docs/decisions.md, D5): "mlp3" = Linear C -> C -> C/2 -> C, ReLU after each, no biases (the
    paper's three hidden layers, the reference's GCFnet.py); "fc" = STNet's own audio head (what the
    released GCFNet weights hold). Output: the activation map f^z (B, n, n), trained against
    `stnet.model.losses.gcf_pseudo_label` on `backbone.cell_centers()`. Transfer to STNet with
    ``stnet.audio.backbone.load_state_dict(gcfnet.backbone.state_dict())``.
    """

    def __init__(self, config: STNetConfig) -> None:
        super().__init__()
        self.config = config
        self.backbone = AudioBackbone(config)
        d = config.width
        widths = (d, d, d // 2, d) if config.gcf_head == "mlp3" else (d, d)
        self.head = mlp(widths, bias=config.gcf_head == "fc", last_relu=True)
        init_weights(self)

    def forward(self, gcf: Tensor) -> Tensor:
        return self.head(self.backbone(gcf).permute(0, 2, 3, 1)).mean(-1)
