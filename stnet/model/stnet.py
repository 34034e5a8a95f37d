"""STNet: the visual branch, the audio branch, cross-modal attention, the position head and the QAM.

One tracking step, for B independent samples (speakers, or a training batch):

    template (B, 3, T, T) --embed_template--> TemplateFeatures (cache it: it changes only on update)
    search crop (B, 3, S, S), raw vgGCF maps (B, m2, G, G) --forward--> STNetOutput
        position (B, 2): the face (u, v) in crop pixels (image position = crop origin + position)
        quality (B,): the QAM score q^s in (0, 1)
        observation: the visual observation O_t from the score map F^v

Images are RGB 0..255, uint8 or float, not normalised; T, S, m2, G come from the configuration
(paper: 127, 120, 3, 40). The model resizes and normalises internally, so callers never depend on a
preset's internal sizes. Use ``with model.inference():`` to track: eval mode (BatchNorm running
statistics, no dropout) under ``torch.inference_mode``, restored afterwards (the reference code tracked
in training mode, so its outputs were random; docs/decisions.md, B1).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import NamedTuple

import torch
from torch import Tensor, nn

from .audio import AudioBranch
from .config import STNetConfig, Thresholds
from .fusion import CrossModalAttention
from .heads import PositionHead, QualityAwareModule, SoftArgmaxHead
from .layers import init_weights
from .presets import get_preset
from .visual import VisualBranch, VisualFeatures


class TemplateFeatures(NamedTuple):
    """Cached template features (B, C, k, k) from `STNet.embed_template`."""

    features: Tensor


class Observation(NamedTuple):
    """One sample's visual observation O_t: the F^v peak and the box scale b_lmax, crop pixels."""

    center: tuple[float, float]
    size: float
    score: float


class VisualObservation(NamedTuple):
    """The visual observation for a batch (all tensors detached).

    score_map: F^v (B, n, n), the channel sum of f^v. score: (B,) max F^v. center: (B, 2) the (u, v)
    crop pixel of that maximum. scale: (B,) index l_max of the search scale whose own map F^v_l peaks
    highest. size: (B,) b_lmax, the side of a target matching the template at that scale,
    T * S / (template_context * search_sizes[l_max]) crop pixels. found: (B,) score >= theta_v (all
    True when theta_v is None).
    """

    score_map: Tensor
    score: Tensor
    center: Tensor
    scale: Tensor
    size: Tensor
    found: Tensor

    def at(self, i: int) -> Observation | None:
        """O_t of sample i, or None when max F^v < theta_v (the paper's O_t = empty set)."""
        if not bool(self.found[i]):
            return None
        u, v = self.center[i].tolist()
        return Observation((u, v), float(self.size[i]), float(self.score[i]))


class STNetOutput(NamedTuple):
    """position (B, 2) crop pixels, quality (B,), observation: `VisualObservation`."""

    position: Tensor
    quality: Tensor
    observation: VisualObservation


class STNet(nn.Module):
    """The STNet network of one configuration (a `STNetConfig` or a preset name: paper, reference, lite)."""

    def __init__(self, config: STNetConfig | str = "paper") -> None:
        super().__init__()
        self.config = get_preset(config) if isinstance(config, str) else config
        c = self.config
        self.audio = AudioBranch(c)
        self.feature_size = self.audio.backbone.cells
        self.visual = VisualBranch(c, self.feature_size)
        self.fusion = CrossModalAttention(c, self.feature_size)
        self.register_buffer("cell_to_crop", self.visual.cell_to_crop().float(), persistent=False)
        self.position_head = (PositionHead(c) if c.position_head == "regress"
                              else SoftArgmaxHead(c, self._cell_centres()))
        self.quality = QualityAwareModule(c, self.feature_size**2)
        self.register_buffer("box_sizes", self.visual.box_sizes().float(), persistent=False)
        init_weights(self)
        self.thresholds: Thresholds | None = None
        """The weights' calibrated template thresholds (from the checkpoint; None: not calibrated)."""

    def embed_template(self, template: Tensor) -> TemplateFeatures:
        """Template image (B, 3, T, T), RGB 0..255 -> features to pass to `forward` in its place."""
        _check_image("template", template, self.config.template_size)
        return TemplateFeatures(self.visual.embed(template))

    def forward(self, template: Tensor | TemplateFeatures, crop: Tensor, gcf: Tensor) -> STNetOutput:
        """One step. template: image (B, 3, T, T) or cached `TemplateFeatures`; crop: (B, 3, S, S) RGB
        0..255; gcf: the raw vgGCF maps (B, m2, G, G) of that crop. See the module docstring."""
        if not crop.shape[0] == gcf.shape[0]:
            raise ValueError(f"batch sizes differ: crop {crop.shape[0]}, gcf {gcf.shape[0]}")
        visual, observation = self.observe(template, crop)
        position, quality = self.fuse(visual, gcf)
        return STNetOutput(position, quality, observation)

    def observe(self, template: Tensor | TemplateFeatures, crop: Tensor) -> tuple[VisualFeatures, VisualObservation]:
        """The visual branch alone: features f^v and the observation O_t. A tracker calls this first, since
        O_t guides the vgGCF maps that `fuse` then needs; `forward` = `observe` + `fuse`."""
        z = template if isinstance(template, TemplateFeatures) else self.embed_template(template)
        _check_image("crop", crop, self.config.crop_size)
        if z.features.shape[0] != crop.shape[0]:
            raise ValueError(f"batch sizes differ: template {z.features.shape[0]}, crop {crop.shape[0]}")
        visual = self.visual(z.features, crop)
        return visual, self._observe(visual)

    def fuse(self, visual: VisualFeatures, gcf: Tensor) -> tuple[Tensor, Tensor]:
        """Audio branch, cross-modal attention and heads on the visual features of `observe`:
        position (B, 2) crop pixels and quality (B,)."""
        tokens = self.fusion(visual.fused, self.audio(gcf))
        return self.position_head(tokens.fused), self.quality(tokens.visual, tokens.audio, tokens.fused)

    @contextmanager
    def inference(self) -> Iterator[STNet]:
        """Eval mode + ``torch.inference_mode`` inside the block; the previous mode is restored after."""
        training = self.training
        self.eval()
        try:
            with torch.inference_mode():
                yield self
        finally:
            self.train(training)

    def _cell_centres(self) -> Tensor:
        """(N, 2) crop pixels (u, v) of the token cells, row-major, by the scales' mean cell-to-crop map."""
        a, b = self.cell_to_crop.mean(0)
        i = torch.arange(self.feature_size, dtype=torch.float32)
        vv, uu = torch.meshgrid(a * i + b, a * i + b, indexing="ij")
        return torch.stack([uu, vv], -1).reshape(-1, 2)

    def _observe(self, visual: VisualFeatures) -> VisualObservation:
        score_map = visual.fused.detach().sum(1)
        n = score_map.shape[-1]
        score, index = score_map.flatten(1).max(1)
        scale = visual.scale_peaks.detach().argmax(1)
        a, b = self.cell_to_crop[scale].unbind(-1)
        center = torch.stack([a * (index % n) + b, a * (index // n) + b], -1)
        theta = self.config.theta_v
        found = torch.ones_like(score, dtype=torch.bool) if theta is None else score >= theta
        return VisualObservation(score_map, score, center, scale, self.box_sizes[scale], found)


def _check_image(name: str, x: Tensor, size: int) -> None:
    if x.dim() != 4 or tuple(x.shape[1:]) != (3, size, size):
        raise ValueError(f"{name}: expected RGB images of shape (B, 3, {size}, {size}), got {tuple(x.shape)}")
