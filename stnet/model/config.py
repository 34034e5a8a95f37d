"""The STNet configuration: every size, width and switch of the network in one frozen dataclass.

A configuration is plain data (numbers, strings, tuples), so it round-trips through JSON exactly
(`to_dict` / `from_dict`) and is stored in every checkpoint. The named configurations are in `presets`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

from ..fields import integer_field, real_field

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


MAX_SIDE = 1024
"""The largest image side (pixels) a configuration may ask for; the paper's largest is 550. A bound on the
memory a stored configuration can make the model allocate."""

_INTEGERS: dict[str, int] = {"template_size": MAX_SIDE, "crop_size": MAX_SIDE, "gcf_size": MAX_SIDE,
                             "audio_size": MAX_SIDE, "gcf_maps": 64, "heads": 64}
"""Integer fields and their largest value (the smallest is 1)."""
_REALS: dict[str, tuple[float, float, str]] = {
    "template_context": (1.0, 8.0, "[]"), "dropout": (0.0, 1.0, "[)"), "xcorr_scale": (0.0, math.inf, "()"),
    "bn_eps": (0.0, 1.0, "()"), "bn_momentum": (0.0, 1.0, "(]"), "ln_eps": (0.0, 1.0, "()"),
}
"""Real fields: (low, high, which ends are included), all finite."""
_SWITCHES = ("share_mha", "ln_after_sum")
MAX_CHANNELS = 4096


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
        """Check every field's type and range (a configuration may come from a file): ValueError naming it."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"STNetConfig.name: expected a non-empty string, got {self.name!r}")
        for field, high in _INTEGERS.items():
            integer_field(getattr(self, field), f"STNetConfig.{field}", 1, high)
        for field, (low, high, ends) in _REALS.items():
            real_field(getattr(self, field), f"STNetConfig.{field}", low, high, ends)
        for field in _SWITCHES:
            if not isinstance(getattr(self, field), bool):
                raise ValueError(f"STNetConfig.{field}: expected true or false, got {getattr(self, field)!r}")
        for field, choices in _CHOICES.items():
            if not isinstance(getattr(self, field), str) or getattr(self, field) not in choices:
                raise ValueError(f"STNetConfig.{field}: expected one of {choices}, got {getattr(self, field)!r}")
        search = _entries(self.search_sizes, "search_sizes", range(1, 9))
        for i, size in enumerate(search):
            integer_field(size, f"STNetConfig.search_sizes[{i}]", 1, MAX_SIDE)
        channels = _entries(self.channels, "channels", range(5, 6))
        if any(integer_field(c, f"STNetConfig.channels[{i}]", 2, MAX_CHANNELS) % 2 for i, c in enumerate(channels)):
            raise ValueError(f"STNetConfig.channels: expected even widths (2 groups), got {channels}")
        if channels[-1] % self.heads or channels[-1] % 4:
            raise ValueError(f"STNetConfig.channels[-1] = {channels[-1]}: expected a multiple of heads = "
                             f"{self.heads} and of 4")
        gcf_range = _entries(self.gcf_range, "gcf_range", range(2, 3))
        low, high = (real_field(v, f"STNetConfig.gcf_range[{i}]", -math.inf, math.inf, "()")
                     for i, v in enumerate(gcf_range))
        if not low < high:
            raise ValueError(f"STNetConfig.gcf_range: expected low < high, got {gcf_range}")
        if self.theta_v is not None and (isinstance(self.theta_v, bool) or not isinstance(self.theta_v, (int, float))
                                         or math.isnan(self.theta_v)):  # +-inf: O_t never / always present
            raise ValueError(f"STNetConfig.theta_v: expected a number (not NaN) or None, got {self.theta_v!r}")
        for field, value in (("search_sizes", search), ("channels", channels), ("gcf_range", gcf_range)):
            object.__setattr__(self, field, value)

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

class Thresholds(NamedTuple):
    """The tracker's template thresholds on the quality q for one set of weights: update when q >= theta1,
    reset when q <= theta2 (0 < theta2 < theta1). `stnet.calibration` measures them on validation scenes
    and keeps them in the checkpoint's header; `PAPER_THRESHOLDS` are the paper's for AV16.3."""

    theta1: float
    theta2: float


PAPER_THRESHOLDS = Thresholds(0.98, 0.94)
"""The paper's AV16.3 thresholds (docs/decisions.md, D2)."""


def _entries(value: Any, field: str, lengths: range) -> tuple:
    """`value` (a list or tuple of `lengths` entries) as a tuple."""
    if not isinstance(value, (list, tuple)) or len(value) not in lengths:
        count = f"{lengths.start}" if len(lengths) == 1 else f"{lengths.start} to {lengths.stop - 1}"
        raise ValueError(f"STNetConfig.{field}: expected a list of {count} entries, got {value!r}")
    return tuple(value)
