"""Named configurations.

- ``paper``: the published system. The reference architecture (127 template, 120 crop resized to
  300/400/500, AlexNetV1 branches, 35 x 35 maps, whole-block LayerNorms, 10,174,720 parameters) with the
  paper's choices where it is explicit and the reference code's where that keeps the released weights
  usable (docs/decisions.md, D3-D9), and the code's bugs fixed (eval mode for inference, no squeeze at
  batch size 1: B1, B14).
- ``reference``: every switchable choice of the authors' code: the same network at the tracking sizes
  300/402/550 with 402 audio maps, and no visual threshold (O_t always present, as the code's separate
  observer never fails; docs/decisions.md, D1, D3). The authors trained at 300/400/500 and 400, which
  ``get_preset("reference").replace(search_sizes=(300, 400, 500), audio_size=400)`` gives). Weights are
  interchangeable with ``paper``: the map size stays 35.
- ``lite``: the same modules for CPUs: narrower channels (16..64), smaller images, per-token LayerNorms
  (so any map size works), 10 x 10 maps, and the soft-argmax position head (``stnet.model.heads``).
  Its 103 px template shows the face with a margin (``template_context`` 2), so the three scales match
  faces of 43, 35 and 30 crop pixels, like the paper's 51, 38 and 30. One tracking step takes 10 to
  14 ms on 2 CPU cores (``docs/model.md``).
"""

from __future__ import annotations

from .config import STNetConfig

PAPER = STNetConfig(name="paper")

REFERENCE = PAPER.replace(name="reference", search_sizes=(300, 402, 550), audio_size=402, theta_v=None)

LITE = STNetConfig(
    name="lite",
    template_size=103,
    template_context=2.0,
    search_sizes=(144, 176, 208),
    audio_size=176,
    channels=(16, 32, 48, 48, 64),
    layernorm="token",
    position_head="softargmax",
)

PRESETS: dict[str, STNetConfig] = {c.name: c for c in (PAPER, REFERENCE, LITE)}


def get_preset(name: str) -> STNetConfig:
    """The configuration of a preset; unknown names raise ValueError listing the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown STNet preset {name!r}: expected one of {sorted(PRESETS)}") from None
