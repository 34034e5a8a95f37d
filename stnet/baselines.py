"""Baselines with the same inputs and outputs as the STNet tracker.

- `track_csrt`: OpenCV's CSRT correlation-filter tracker (opencv-contrib), initialised on the same face
  box as STNet; the estimate is the box centre.
- `track_stgcf`: audio only, the full-image stGCF peak (the paper's AO).
- `track_visual`: the STNet visual branch alone with a fixed template (the paper's VO).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import cv2
import numpy as np
import torch

from avgeom import AcousticSetup, GCCStream, MapGrid, StGCFStream, image_grid

from .crops import search_crop, template
from .data.sequence import Sequence
from .model import STNet
from .tracks import Track


def track_csrt(frames: Iterable[np.ndarray], times: np.ndarray, init_box: tuple[float, float, float, float],
               speaker: str = "person1", first_frame: int = 0) -> Track:
    """Run CSRT over RGB `frames` (H, W, 3) uint8 starting from `init_box` (x, y, w, h) on the first one.

    Where CSRT reports a failure the previous position is kept and the state says "lost".
    """
    x, y, w, h = (float(v) for v in init_box)
    if not (w >= 1 and h >= 1):
        raise ValueError(f"init_box: expected width and height >= 1 px, got {init_box}")
    tracker = cv2.TrackerCSRT.create()
    uv, states = [], []
    for i, frame in enumerate(frames):
        bgr = cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR)
        if i == 0:
            h_img, w_img = bgr.shape[:2]
            box = _clipped_box((x, y, w, h), w_img, h_img)
            tracker.init(bgr, box)
            centre, state = (x + w / 2, y + h / 2), "init"
        else:
            ok, box = tracker.update(bgr)
            if ok:
                centre, state = (box[0] + box[2] / 2, box[1] + box[3] / 2), "track"
            else:
                state = "lost"
        uv.append(centre)
        states.append(state)
    n = len(uv)
    if n != len(times):
        raise ValueError(f"times: expected one time per frame ({n}), got {len(times)}")
    return Track(speaker, np.arange(first_frame, first_frame + n), np.asarray(times, dtype=float), np.array(uv),
                 state=states)


def _clipped_box(box: tuple[float, float, float, float], width: int, height: int) -> tuple[int, int, int, int]:
    """An integer box of at least 4x4 px inside the image (CSRT rejects boxes that leave it): a box that
    overlaps the image but sticks out is cropped to the image, then shifted inward to 4 px if smaller."""
    x, y, w, h = box
    x0, y0 = max(0, round(x)), max(0, round(y))
    x1, y1 = min(width, round(x + w)), min(height, round(y + h))
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"init_box {box}: it does not overlap the {width}x{height} image")
    bw, bh = max(4, x1 - x0), max(4, y1 - y0)
    return min(x0, width - bw), min(y0, height - bh), bw, bh


def track_stgcf(sequence: Sequence, cam: str, depths: Any, speaker: str = "audio") -> Track:
    """Audio-only (the paper's AO / stGCF): per video frame, the peak pixel of the full-image stGCF
    (120 x 96 grid at `depths`, the 15 audio frames ending at the frame's time); 3D = that pixel at the
    peak's depth. Frames without 15 audio frames of recorded history are NaN, state "no-audio"."""
    rig = sequence.rig
    camera = rig.cameras[cam]
    setup = AcousticSetup.from_rig(rig)
    stream = GCCStream(setup)
    full = StGCFStream(stream, MapGrid(camera, image_grid(camera.width, camera.height), depths, setup))
    framing = stream.framing
    times = sequence.frame_times(cam)
    uv, xyz, states, fed = np.full((len(times), 2), np.nan), np.full((len(times), 3), np.nan), [], 0
    for i, t in enumerate(times):
        newest = framing.audio_frame(t, 1.0)  # t seconds = frame t at 1 frame/s
        need = newest * framing.hop + framing.length  # samples that complete audio frame `newest`
        if newest < full.m1 - 1 or need > sequence.audio.num_samples:
            states.append("no-audio")
            continue
        if need > fed:
            stream.push(sequence.audio.read(fed, need))
            fed = need
        res = full.at_audio_frame(newest)
        uv[i] = res.peak_uv.numpy()
        xyz[i] = camera.backproject(res.peak_uv, torch.tensor(res.depth, dtype=torch.float64)).numpy()
        states.append("track")
    return Track(speaker, np.arange(len(times)), times, uv, xyz, state=states)


def track_visual(model: STNet, sequence: Sequence, cam: str, init_box: tuple[float, float, float, float],
                 first_frame: int = 0, speaker: str = "person1") -> Track:
    """Visual-only (the paper's VO): the STNet visual branch alone with the fixed initial template; each
    frame's estimate is the observation O_t in the search crop around the last estimate (kept where
    max F^v < θv, state "no-face")."""
    c = model.config
    x, y, w, h = init_box
    side = max(w, h) * c.template_context
    centre = (x + w / 2, y + h / 2)
    first = sequence.frame(cam, first_frame)
    tmpl = template(first, (centre[0] - side / 2, centre[1] - side / 2, side, side), c.template_size)
    times = sequence.frame_times(cam)[first_frame:]
    uv, states = [centre], ["init"]
    with model.inference():
        z = model.embed_template(torch.from_numpy(tmpl[None]).permute(0, 3, 1, 2).float())
        for i in range(first_frame + 1, first_frame + len(times)):
            crop, (ox, oy) = search_crop(sequence.frame(cam, i), centre, c.crop_size)
            _, obs = model.observe(z, torch.from_numpy(crop[None]).permute(0, 3, 1, 2).float())
            found = obs.at(0)
            if found is not None:
                centre = (ox + found.center[0], oy + found.center[1])
            uv.append(centre)
            states.append("track" if found is not None else "no-face")
    return Track(speaker, np.arange(first_frame, first_frame + len(times)), times, np.array(uv), state=states)
