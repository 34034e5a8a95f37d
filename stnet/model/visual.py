"""The visual branch: a Siamese AlexNetV1 shared by template and search images, depthwise
cross-correlation, and the multi-scale fusion f^v = up(f_1) + f_2 + down(f_3).

Geometry. The backbone has no padding, so a feature cell i sits at input pixel stride * i + offset
(`GridGeometry`; AlexNetV1: 8 * i + 43; after the 6 x 6 template correlation: 8 * i + 63).
Resizes are nearest neighbour ("nearest-exact", the centre-aligned rule: output pixel p shows input pixel
floor((p + 0.5) * n_in / n_out)) for images and bilinear with align_corners=False for feature maps; both
map a position p of the output to (p + 0.5) * n_in / n_out - 0.5 of the input, which `_resize_map`
inverts exactly. Pixels are 0-based, centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn
from torch.nn.functional import conv2d, interpolate

from .config import STNetConfig

# conv1..conv5 of AlexNetV1: (kernel, stride, groups, max-pool 3 s2 after it)
_CONVS = ((11, 2, 1, True), (5, 1, 2, True), (3, 1, 1, False), (3, 1, 2, False), (3, 1, 2, False))


class GridGeometry(NamedTuple):
    """Where the cells of a feature map sit in the input: cell i is centred on input pixel
    ``stride * i + offset``; a ``size``-pixel input gives ``cells(size)`` cells per axis."""

    stride: int
    offset: float
    layers: tuple[tuple[int, int], ...]  # (kernel, stride) of each spatial layer, in order

    def cells(self, size: int) -> int:
        for k, s in self.layers:
            size = (size - k) // s + 1
        return size

    def then(self, kernel: int, stride: int = 1) -> GridGeometry:
        """The geometry after one more layer (a correlation, conv6)."""
        return GridGeometry(self.stride * stride, self.offset + self.stride * (kernel - 1) / 2,
                            (*self.layers, (kernel, stride)))


def _alexnet_geometry() -> GridGeometry:
    g = GridGeometry(1, 0.0, ())
    for k, s, _, pool in _CONVS:
        g = g.then(k, s)
        if pool:
            g = g.then(3, 2)
    return g


ALEXNET = _alexnet_geometry()
"""AlexNetV1's output grid: cell i at input pixel 8 * i + 43; a 127 px input gives 6 x 6 cells."""


def alexnet(config: STNetConfig, *, in_channels: int = 3, audio: bool = False) -> nn.Sequential:
    """AlexNetV1 (``ALEXNET`` geometry) with widths ``config.channels``: conv1 k11 s2 + max-pool, conv2
    k5 groups 2 + max-pool, conv3 k3, conv4 k3 groups 2, conv5 k3 groups 2; BN + ReLU after conv1..conv4.

    ``audio=True`` builds AlexNetV1_au: BN + ReLU after conv5 too, and conv6 = Conv(c5, c5, k, groups 2),
    no BN, no ReLU, k = the template's feature side (`template_cells`). Children are named conv1..conv6,
    each a Sequential (conv, BN, ReLU, pool).
    """
    net = nn.Sequential()
    c_in = in_channels
    for i, ((k, s, groups, pool), c_out) in enumerate(zip(_CONVS, config.channels), start=1):
        layers: list[nn.Module] = [nn.Conv2d(c_in, c_out, k, s, groups=groups)]
        if i < 5 or audio:
            layers += [nn.BatchNorm2d(c_out, eps=config.bn_eps, momentum=config.bn_momentum), nn.ReLU(inplace=True)]
        if pool:
            layers.append(nn.MaxPool2d(3, 2))
        net.add_module(f"conv{i}", nn.Sequential(*layers))
        c_in = c_out
    if audio:
        net.add_module("conv6", nn.Sequential(nn.Conv2d(c_in, c_in, template_cells(config), groups=2)))
    return net


def template_cells(config: STNetConfig) -> int:
    """Side k of the template features (6 for a 127 px template); raises if the template is too small."""
    k = ALEXNET.cells(config.template_size)
    if k < 1:
        raise ValueError(f"STNetConfig.template_size = {config.template_size}: under the backbone's 87 px field")
    return k


def resize_image(x: Tensor, size: int) -> Tensor:
    """Nearest-neighbour resize of images (B, C, H, W) to (B, C, size, size) ("nearest-exact"), in
    channels-last memory (the CPU convolutions run about 1.7 times faster on it)."""
    return interpolate(x, size=(size, size), mode="nearest-exact").contiguous(memory_format=torch.channels_last)


def _resize_map(n_out: int, n_in: int) -> tuple[float, float]:
    """(a, b) with input position = a * output position + b for the resizes of this module."""
    r = n_in / n_out
    return r, 0.5 * r - 0.5


class DepthwiseXCorr(nn.Module):
    """Depthwise cross-correlation: each search channel correlated with the same template channel.

    Shapes: template features z (B, C, k, k), search features x (B, C, H, W) -> (B, C, H-k+1, W-k+1),
    times ``scale``. One grouped convolution over the batch.
    """

    def __init__(self, scale: float) -> None:
        super().__init__()
        self.scale = scale

    def forward(self, z: Tensor, x: Tensor) -> Tensor:
        b, c, h, w = x.shape
        out = conv2d(x.reshape(1, b * c, h, w), z.reshape(b * c, 1, *z.shape[-2:]), groups=b * c)
        return out.reshape(b, c, *out.shape[-2:]) * self.scale


class VisualFeatures(NamedTuple):
    """Output of the visual branch.

    fused: f^v (B, C, n, n), the sum of the per-scale correlation maps resized to n x n.
    scale_peaks: (B, L) max over the map of each scale's channel-summed correlation F^v_l.
    """

    fused: Tensor
    scale_peaks: Tensor


class VisualBranch(nn.Module):
    """Siamese AlexNetV1 + depthwise correlation + multi-scale fusion (paper: f^v).

    Inputs are RGB in 0..255 (uint8 or float), not normalised. ``embed`` takes the template
    (B, 3, T, T), T = ``config.template_size``; ``forward`` takes its features and the search crop
    (B, 3, S, S), S = ``config.crop_size``, resizes the crop to each of ``config.search_sizes``
    (nearest neighbour), correlates and fuses at ``feature_size`` x ``feature_size``.
    """

    def __init__(self, config: STNetConfig, feature_size: int) -> None:
        super().__init__()
        self.config = config
        self.feature_size = feature_size
        self.backbone = alexnet(config)
        self.xcorr = DepthwiseXCorr(config.xcorr_scale)
        self.geometry = ALEXNET.then(template_cells(config))
        self.scale_cells = tuple(self.geometry.cells(s) for s in config.search_sizes)
        if min(self.scale_cells) < 1:
            raise ValueError(
                f"STNetConfig.search_sizes = {config.search_sizes}: every size must exceed the template's "
                f"{config.template_size} px receptive field"
            )

    def embed(self, template: Tensor) -> Tensor:
        """Template features (B, C, k, k) from the template image (B, 3, T, T), 0..255."""
        return self.backbone(template.to(self._dtype()).contiguous(memory_format=torch.channels_last))

    def forward(self, template_features: Tensor, crop: Tensor) -> VisualFeatures:
        """f^v and the per-scale peaks for the crop (B, 3, S, S), 0..255, given ``embed``'s features."""
        crop = crop.to(self._dtype())
        n = self.feature_size
        fused, peaks = None, []
        for size in self.config.search_sizes:
            corr = self.xcorr(template_features, self.backbone(resize_image(crop, size)))
            peaks.append(corr.sum(1).flatten(1).amax(1))
            if corr.shape[-1] != n:
                corr = interpolate(corr, size=(n, n), mode="bilinear", align_corners=False)
            fused = corr if fused is None else fused + corr
        return VisualFeatures(fused, torch.stack(peaks, 1))

    def cell_to_crop(self) -> Tensor:
        """(L, 2) affine maps (a, b), crop pixel = a * i + b, from a fused-map cell index i to the crop,
        one per search scale (resize n -> scale cells, correlation cell -> search pixel, search pixel
        -> crop pixel)."""
        n, crop, g = self.feature_size, self.config.crop_size, self.geometry
        maps = []
        for size, cells in zip(self.config.search_sizes, self.scale_cells):
            a1, b1 = _resize_map(n, cells)  # fused cell -> scale cell
            a3, b3 = _resize_map(size, crop)  # search pixel -> crop pixel
            a, b = a1 * g.stride, b1 * g.stride + g.offset  # fused cell -> search pixel
            maps.append((a3 * a, a3 * b + b3))
        return torch.tensor(maps, dtype=torch.float64)

    def box_sizes(self) -> Tensor:
        """(L,) the side of a target that matches the template at each scale, crop pixels:
        T * S / (context * size_l) (the template shows the target box enlarged by ``template_context``)."""
        c = self.config
        side = c.template_size * c.crop_size / c.template_context
        return torch.tensor([side / s for s in c.search_sizes], dtype=torch.float64)

    def _dtype(self) -> torch.dtype:
        return self.backbone.conv1[0].weight.dtype
