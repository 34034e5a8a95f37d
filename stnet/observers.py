"""Visual observers: what gives the STNet tracker its visual observation O_t of one speaker.

The paper's reference code took O_t from a separate, pretrained Siamese tracker; this project's tracker
takes it by default from an observer chosen here (`TrackerConfig.observer`):

- ``"stnet"``: STNet's own visual branch, the peak of F^v in the search crop (the paper's VO);
- ``"csrt"``: OpenCV's CSRT correlation-filter tracker (opencv-contrib), one per speaker, restarted by the
  tracker wherever the audio-visual estimate overrules it (`stnet.tracker`, docs/tracker.md).
- ``"kcf"``: OpenCV's KCF the same way: an update costs a small fraction of CSRT's (0.36 ms against
  38-40 ms on a validation face), so the tracker keeps its speed with several speakers, but it keeps
  identities through crossings less well (docs/tracker.md).
- ``"auto"``: CSRT while the tracker follows several speakers (its appearance model keeps identities
  apart where people cross), STNet's own branch while it follows one (the audio-pulled crop finds a
  speaker again who left the view, where CSRT stays on the background; CSRT keeps observing, unused,
  so that it is current when a second speaker joins); chosen on validation scenes.

An external observer follows `VisualObserver`: ``start(image, box)`` on the initial face box,
``observe(image)`` per frame (the face box, or None when it has lost the target), ``start`` again at
a box the tracker chose. Images are RGB (H, W, 3) uint8; boxes (x, y, w, h) px.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import cv2
import numpy as np

from .crops import ImageBox

OBSERVERS = ("stnet", "csrt", "kcf", "auto")
"""The observer names `TrackerConfig.observer` accepts."""


class VisualObserver(Protocol):
    """One speaker's external visual observer (see the module docstring)."""

    def start(self, image: np.ndarray, box: ImageBox) -> None: ...

    def observe(self, image: np.ndarray) -> ImageBox | None: ...


OPENCV_TRACKERS: dict[str, Callable[[], cv2.Tracker]] = {"csrt": cv2.TrackerCSRT.create, "kcf": cv2.TrackerKCF.create}
"""The OpenCV trackers an `OpenCVObserver` runs, by observer name (default parameters)."""
LOST_AT_FAILURE = frozenset({"csrt"})
"""The OpenCV trackers whose state a reported failure destroys: CSRT then sets its target centre to
(-1, -1) and from the next frame on searches the image's top-left corner (a box there is a wrong one);
KCF keeps its last place and may find the target there again."""


class OpenCVObserver:
    """One OpenCV tracker (`OPENCV_TRACKERS`: "csrt" or "kcf") on one target; `start` again to restart it
    at another box."""

    def __init__(self, kind: str = "csrt") -> None:
        if kind not in OPENCV_TRACKERS:
            raise ValueError(f"kind: expected one of {', '.join(OPENCV_TRACKERS)}, got {kind!r}")
        self.kind = kind
        self._tracker: cv2.Tracker | None = None
        self.failed = False
        """Whether a tracker of `LOST_AT_FAILURE` reported a failure since the last `start`."""

    def start(self, image: np.ndarray, box: ImageBox) -> None:
        """(Re)initialise on `box` (x, y, w, h) px in `image`; a box partly outside is cut to the image."""
        h, w = image.shape[:2]
        self._tracker = OPENCV_TRACKERS[self.kind]()
        self._tracker.init(_bgr(image), clipped_box(box, w, h))
        self.failed = False

    def observe(self, image: np.ndarray) -> ImageBox | None:
        """The target's box in `image`, or None where the tracker reports a failure (for a tracker of
        `LOST_AT_FAILURE`, also on every frame after one, until `start`)."""
        if self._tracker is None:
            raise RuntimeError("OpenCVObserver.observe: call start first")
        if self.failed:
            return None
        ok, box = self._tracker.update(_bgr(image))
        if not ok:
            self.failed = self.kind in LOST_AT_FAILURE
            return None
        return tuple(float(b) for b in box)  # type: ignore[return-value]


def make_observer(name: str) -> VisualObserver | None:
    """A new external observer by name (CSRT for ``"csrt"`` and ``"auto"``, KCF for ``"kcf"``), or None
    for ``"stnet"`` (the model's own visual branch)."""
    if name not in OBSERVERS:
        raise ValueError(f"observer: expected one of {', '.join(OBSERVERS)}, got {name!r}")
    if name == "stnet":
        return None
    return OpenCVObserver("csrt" if name == "auto" else name)


def clipped_box(box: ImageBox, width: int, height: int) -> tuple[int, int, int, int]:
    """An integer box of at least 4x4 px inside the image (CSRT rejects boxes that leave it): a box that
    overlaps the image but sticks out is cropped to the image, then shifted inward to 4 px if smaller."""
    x, y, w, h = box
    x0, y0 = max(0, round(x)), max(0, round(y))
    x1, y1 = min(width, round(x + w)), min(height, round(y + h))
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"box {box}: it does not overlap the {width}x{height} image")
    bw, bh = max(4, x1 - x0), max(4, y1 - y0)
    return min(x0, width - bw), min(y0, height - bh), bw, bh


def _bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)
