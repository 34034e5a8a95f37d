"""Baselines with the same inputs and outputs as the STNet tracker.

- `track_csrt`: OpenCV's CSRT correlation-filter tracker (opencv-contrib), initialised on the same face
  box as STNet; the estimate is the box centre.
- `track_stgcf`: audio only, the full-image stGCF peak (the paper's AO).
- `track_gcf3d`: audio only, the peak of the plain GCF on a 3D lattice over the room, projected into the
  camera (the paper's "GCF" row of its sound-source-localisation table).
- `track_visual`: the STNet visual branch alone with a fixed template (the paper's VO).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import cv2
import numpy as np
import torch

from avgeom import AcousticSetup, GCCStream, GCFOperator, MapGrid, StGCFStream, image_grid, room_grid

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


def _newest_audio_frames(sequence: Sequence, cam: str, stream: GCCStream, history: int) -> Iterator[int | None]:
    """Per video frame of `cam`, push the audio up to its time into `stream` and yield the newest complete
    audio frame ending there, or None where the recording has no `history` audio frames ending there."""
    framing, fed = stream.framing, 0
    for t in sequence.frame_times(cam):
        newest = framing.audio_frame(t, 1.0)  # t seconds = frame t at 1 frame/s
        need = newest * framing.hop + framing.length  # samples that complete audio frame `newest`
        if newest < history - 1 or need > sequence.audio.num_samples:
            yield None
            continue
        if need > fed:
            stream.push(sequence.audio.read(fed, need))
            fed = need
        yield newest


def _audio_track(sequence: Sequence, cam: str, stream: GCCStream, history: int,
                 locate: Callable[[int], tuple[Any, Any, str]], speaker: str) -> Track:
    """One audio-only estimate per video frame: `locate(newest audio frame)` -> (uv, xyz, state) once
    `history` audio frames exist; before (or past the recording) NaN, state "no-audio"."""
    times = sequence.frame_times(cam)
    uv, xyz, states = np.full((len(times), 2), np.nan), np.full((len(times), 3), np.nan), []
    for i, newest in enumerate(_newest_audio_frames(sequence, cam, stream, history)):
        if newest is None:
            states.append("no-audio")
            continue
        uv[i], xyz[i], state = locate(newest)
        states.append(state)
    return Track(speaker, np.arange(len(times)), times, uv, xyz, state=states)


def track_stgcf(sequence: Sequence, cam: str, depths: Any, speaker: str = "audio") -> Track:
    """Audio-only (the paper's AO / stGCF): per video frame, the peak pixel of the full-image stGCF
    (120 x 96 grid at `depths`, the 15 audio frames ending at the frame's time); 3D = that pixel at the
    peak's depth. Frames without 15 audio frames of recorded history are NaN, state "no-audio"."""
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup)
    full = StGCFStream(stream, MapGrid(camera, image_grid(camera.width, camera.height), depths, setup))

    def locate(newest: int) -> tuple[Any, Any, str]:
        res = full.at_audio_frame(newest)
        xyz = camera.backproject(res.peak_uv, torch.tensor(res.depth, dtype=torch.float64))
        return res.peak_uv.numpy(), xyz.numpy(), "track"

    return _audio_track(sequence, cam, stream, full.m1, locate, speaker)


def track_gcf3d(sequence: Sequence, cam: str, step: float = 0.1, speaker: str = "audio") -> Track:
    """Audio-only, plain GCF in 3D (the paper's "GCF" localisation row): per video frame, the GCF of the
    newest 40 ms audio frame (no temporal window, no depth planes) on a `step`-metre lattice filling the
    rig's room box; xyz = its peak, uv = the peak projected into `cam`. A peak the camera cannot image
    (behind it or beyond its lens model) has uv NaN, state "not-imaged"; no audio yet: "no-audio"."""
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup, history=1)
    points = room_grid(*sequence.rig.room, step)
    field = GCFOperator(setup.lag_index(points), setup.width, setup.mask(points))

    def locate(newest: int) -> tuple[Any, Any, str]:
        values = field(stream.frames(torch.tensor([newest])), torch.float64)[0]
        peak = points.reshape(-1, 3)[int(values.argmax())]
        uv = camera.project(peak).numpy()
        return uv, peak.numpy(), "track" if np.isfinite(uv).all() else "not-imaged"

    return _audio_track(sequence, cam, stream, 1, locate, speaker)


def track_visual(model: STNet, sequence: Sequence, cam: str, init_box: tuple[float, float, float, float],
                 first_frame: int = 0, speaker: str = "person1") -> Track:
    """Visual-only (the paper's VO): the STNet visual branch alone with the fixed initial template; each
    frame's estimate is the observation O_t in the search crop around the last estimate (kept where
    max F^v < θv, state "no-face"), clamped to the image (state "clamped"), as the tracker's is."""
    c = model.config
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
            found = obs.at(0)
            state = "track" if found is not None else "no-face"
            if found is not None:
                u, v = ox + found.center[0], oy + found.center[1]
                centre = (min(max(u, 0.0), width - 1.0), min(max(v, 0.0), height - 1.0))
                if centre != (u, v):
                    state = "clamped"
            uv.append(centre)
            states.append(state)
    return Track(speaker, np.arange(first_frame, first_frame + len(times)), times, np.array(uv), state=states)
