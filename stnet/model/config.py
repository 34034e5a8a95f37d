"""The STNet configuration: every size, width and switch of the network in one frozen dataclass.

A configuration is plain data (numbers, strings, tuples), so it round-trips through JSON exactly
(`to_dict` / `from_dict`) and is stored in every checkpoint. The named configurations are in `presets`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

_CHOICES: dict[str, tuple[str, ...]] = {
    "audio_head": ("fc", "none"),
    "gcf_head": ("mlp3", "fc"),
    "pe_in": ("qkv", "qk"),
    "layernorm": ("whole", "token"),
    "position_head": ("regress", "softargmax"),
}

_ADDED: dict[str, Any] = {"position_head": "regress"}
"""Fields added after checkpoints were first written, with the value that reproduces those checkpoints:
`from_dict` fills them in when a stored configuration lacks them."""


GRID_STEP = 3.0
"""Nominal spacing of the vgGCF grid over the search crop, pixels: a crop of S px gets floor(S / 3) points
per axis, ends included (120 px: 40 x 40 maps, 3.08 px apart, as the reference code's linspace; the
paper says 3 px; docs/decisions.md, D17). The tracker and the training samples use it;
`STNetConfig.gcf_grid_step` checks that a model fits it."""


@dataclass(frozen=True)
class STNetConfig:
    """Sizes (pixels), widths and switches of one STNet.

    Inputs. ``template_size``: side of the square template image; ``template_context``: the side of the
    image region the template shows over the target box's max(w, h) (1 = the box alone, the
    reference's; 2 = a margin of half the box on each side); ``crop_size``: side of the search crop cut
    from the frame; ``search_sizes``: the sides the crop is resized to (nearest neighbour), one visual
    scale each; ``gcf_maps``, ``gcf_size``: the number (m2) and side of the raw vgGCF maps over the
    crop; ``audio_size``: the side they are resized to (nearest neighbour) before the audio CNN;
    ``gcf_range``: the (low, high) GCF values mapped to [0, 1] (the reference's (G + 0.01) / 0.51).

    Network. ``channels``: output widths of conv1..conv5 of both AlexNet branches (conv2, conv4, conv5
    and the audio conv6 use 2 groups, so all must be even); the last is the token width d of the
    attention, split over ``heads``. ``dropout``: attention and output dropout. ``xcorr_scale``: factor
    on the depthwise cross-correlation. ``bn_*``, ``ln_eps``: normalisation constants.

    Switches: where the paper's text and the reference code differ, each is a setting whose code in
    ``docs/decisions.md`` says which source the default follows and why. ``audio_head`` (D4) fc =
    Linear(d, d) + ReLU on the audio features (the code), none = the CNN output itself (the paper's
    text); ``gcf_head`` (D5) the GCFNet pre-training head, mlp3 = 3 bias-free layers (the paper), fc =
    the STNet audio head; ``share_mha`` (D6) one attention module for both directions; ``pe_in`` (D7)
    qkv = the positional encoding is added to the features (so it enters queries, keys and values), qk
    = to queries and keys only; ``layernorm`` (D8) whole = each LayerNorm normalises a sample's whole
    feature block, with an elementwise affine of that shape, token = each token's d channels;
    ``ln_after_sum`` (D9) a LayerNorm on the sum of the two attention outputs. ``position_head`` (ours)
    regress = the paper's MLP on the max over tokens, softargmax = the expected token-cell centre under
    a softmax over tokens (`stnet.model.heads`). ``theta_v`` (D1, the paper's own visual observation):
    the visual confidence threshold on max F^v for the observation O_t (0.3 AV16.3, 0.35 CAV3D); None =
    no threshold, O_t always present (the reference code's observer never fails).
    """

    name: str = "paper"
    template_size: int = 127
    template_context: float = 1.0
    crop_size: int = 120
    search_sizes: tuple[int, ...] = (300, 400, 500)
    gcf_maps: int = 3
    gcf_size: int = 40
    audio_size: int = 400
    gcf_range: tuple[float, float] = (-0.01, 0.50)
    channels: tuple[int, int, int, int, int] = (96, 256, 384, 384, 256)
    heads: int = 8
    dropout: float = 0.1
    xcorr_scale: float = 0.001
    bn_eps: float = 1e-6
    bn_momentum: float = 0.05
    ln_eps: float = 1e-6
    audio_head: Literal["fc", "none"] = "fc"
    gcf_head: Literal["mlp3", "fc"] = "mlp3"
    share_mha: bool = True
    pe_in: Literal["qkv", "qk"] = "qkv"
    layernorm: Literal["whole", "token"] = "whole"
    ln_after_sum: bool = True
    position_head: Literal["regress", "softargmax"] = "regress"
    theta_v: float | None = 0.3

    def __post_init__(self) -> None:
        for field in ("search_sizes", "gcf_range", "channels"):  # lists (from JSON or a caller) become tuples
            object.__setattr__(self, field, tuple(getattr(self, field)))
        for field, choices in _CHOICES.items():
            if getattr(self, field) not in choices:
                raise ValueError(f"STNetConfig.{field}: expected one of {choices}, got {getattr(self, field)!r}")
        if len(self.channels) != 5 or any(c <= 0 or c % 2 for c in self.channels):
            raise ValueError(f"STNetConfig.channels: expected 5 positive even widths, got {self.channels}")
        if self.channels[-1] % self.heads or self.channels[-1] % 4:
            raise ValueError(
                f"STNetConfig.channels[-1] = {self.channels[-1]}: expected a multiple of heads = {self.heads} and of 4"
            )
        if not self.search_sizes:
            raise ValueError("STNetConfig.search_sizes: expected at least one size")
        sizes = {"template_size": self.template_size, "crop_size": self.crop_size, "gcf_size": self.gcf_size,
                 "audio_size": self.audio_size, "gcf_maps": self.gcf_maps, "heads": self.heads}
        for field, value in sizes.items():
            if value < 1:
                raise ValueError(f"STNetConfig.{field}: expected a positive integer, got {value}")
        if min(self.search_sizes) < 1:
            raise ValueError(f"STNetConfig.search_sizes: expected positive sizes, got {self.search_sizes}")
        if not self.template_context >= 1.0:
            raise ValueError(f"STNetConfig.template_context: expected >= 1, got {self.template_context}")
        if not self.gcf_range[0] < self.gcf_range[1]:
            raise ValueError(f"STNetConfig.gcf_range: expected low < high, got {self.gcf_range}")

    @property
    def width(self) -> int:
        """The token width d (the last backbone width)."""
        return self.channels[-1]

    def gcf_grid_step(self) -> float:
        """`GRID_STEP` px, after checking that a `crop_size` crop gives `gcf_size` grid points per axis
        at that spacing (else ValueError)."""
        points = math.floor(self.crop_size / GRID_STEP)
        if points != self.gcf_size:
            raise ValueError(f"model: a {self.crop_size} px crop gives {points} vgGCF grid points per axis at "
                             f"{GRID_STEP} px, the model expects gcf_size = {self.gcf_size}")
        return GRID_STEP

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> STNetConfig:
        """Inverse of `to_dict`; unknown or missing fields raise ValueError naming them (fields added
        since older checkpoints, `_ADDED`, take the value those checkpoints were written with)."""
        fields = {f.name for f in dataclasses.fields(cls)}
        data = {**_ADDED, **data}
        unknown, missing = sorted(set(data) - fields), sorted(fields - set(data))
        if unknown or missing:
            raise ValueError(f"STNetConfig: unknown fields {unknown}, missing fields {missing}")
        return cls(**data)

    def replace(self, **changes: Any) -> STNetConfig:
        """A copy with some fields changed (unknown names raise TypeError)."""
        return dataclasses.replace(self, **changes)
