"""OpenCV's CSRT tracker as a baseline: the centre of its box, from the same initial face box as STNet."""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from ..crops import ImageBox
from ..tracks import Track


def track_csrt(frames: Iterable[np.ndarray], times: np.ndarray, init_box: ImageBox,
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


def _clipped_box(box: ImageBox, width: int, height: int) -> tuple[int, int, int, int]:
    """An integer box of at least 4x4 px inside the image (CSRT rejects boxes that leave it): a box that
    overlaps the image but sticks out is cropped to the image, then shifted inward to 4 px if smaller."""
    x, y, w, h = box
    x0, y0 = max(0, round(x)), max(0, round(y))
    x1, y1 = min(width, round(x + w)), min(height, round(y + h))
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"init_box {box}: it does not overlap the {width}x{height} image")
    bw, bh = max(4, x1 - x0), max(4, y1 - y0)
    return min(x0, width - bw), min(y0, height - bh), bw, bh
