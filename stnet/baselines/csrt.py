"""OpenCV's CSRT tracker as a baseline: the centre of its box, from the same initial face box as STNet."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..crops import ImageBox, box_centre
from ..observers import OpenCVObserver
from ..tracks import Track


def track_csrt(frames: Iterable[np.ndarray], times: np.ndarray, init_box: ImageBox,
               speaker: str = "person1", first_frame: int = 0) -> Track:
    """Run CSRT over RGB `frames` (H, W, 3) uint8 starting from `init_box` (x, y, w, h) on the first one.

    Where CSRT reports a failure the previous position is kept and the state says "lost".
    """
    x, y, w, h = (float(v) for v in init_box)
    if not (w >= 1 and h >= 1):
        raise ValueError(f"init_box: expected width and height >= 1 px, got {init_box}")
    tracker = OpenCVObserver("csrt")
    uv, states = [], []
    for i, frame in enumerate(frames):
        if i == 0:
            tracker.start(frame, (x, y, w, h))
            centre, state = (x + w / 2, y + h / 2), "init"
        else:
            box = tracker.observe(frame)
            if box is not None:
                centre, state = box_centre(box), "track"
            else:
                state = "lost"
        uv.append(centre)
        states.append(state)
    n = len(uv)
    if n != len(times):
        raise ValueError(f"times: expected one time per frame ({n}), got {len(times)}")
    return Track(speaker, np.arange(first_frame, first_frame + n), np.asarray(times, dtype=float), np.array(uv),
                 state=states)
