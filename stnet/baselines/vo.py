"""Visual only, the paper's VO: the STNet visual branch alone, with the fixed initial template."""

from __future__ import annotations

import numpy as np
import torch

from ..crops import ImageBox, search_crop, template
from ..data import Sequence
from ..model import PRESETS, STNet, get_preset
from ..tracks import Track


def track_visual(model: STNet, sequence: Sequence, cam: str, init_box: ImageBox,
                 first_frame: int = 0, speaker: str = "person1") -> Track:
    """Visual-only (the paper's VO): the STNet visual branch alone with the fixed initial template; each
    frame's estimate is the observation O_t in the search crop around the last estimate (kept where
    max F^v < θv, state "no-face"), clamped to the image (state "clamped"), as the tracker's is. θv is the
    preset's (the paper's), not the weights' calibrated one: that is measured for the tracker, which falls
    back on the audio where O_t is none, while VO would stand still (docs/evaluation.md)."""
    c = model.config
    theta_v = get_preset(c.name).theta_v if c.name in PRESETS else c.theta_v
    x, y, w, h = init_box
    side = max(w, h) * c.template_context
    centre = (x + w / 2, y + h / 2)
    first = sequence.frame(cam, first_frame)
    height, width = first.shape[:2]
    tmpl = template(first, (centre[0] - side / 2, centre[1] - side / 2, side, side), c.template_size)
    times = sequence.frame_times(cam)[first_frame:]
    uv, states = [centre], ["init"]
    with model.inference():
        z = model.embed_template(torch.from_numpy(tmpl[None]).permute(0, 3, 1, 2).float())
        for i in range(first_frame + 1, first_frame + len(times)):
            crop, (ox, oy) = search_crop(sequence.frame(cam, i), centre, c.crop_size)
            _, obs = model.observe(z, torch.from_numpy(crop[None]).permute(0, 3, 1, 2).float())
            found = theta_v is None or float(obs.score[0]) >= theta_v
            state = "track" if found else "no-face"
            if found:
                u, v = ox + float(obs.center[0, 0]), oy + float(obs.center[0, 1])
                centre = (min(max(u, 0.0), width - 1.0), min(max(v, 0.0), height - 1.0))
                if centre != (u, v):
                    state = "clamped"
            uv.append(centre)
            states.append(state)
    return Track(speaker, np.arange(first_frame, first_frame + len(times)), times, np.array(uv), state=states)
