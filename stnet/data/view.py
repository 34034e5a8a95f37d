"""A view of another sequence: a range of each camera's frames, optionally on another clock, with
stand-in face boxes where the ground truth has none.

Frame k of the view is frame ``first + k`` of the underlying sequence; the audio, the rig and the ground
truth are the underlying ones (ground truth rows sliced to the range).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .sequence import GroundTruth, Sequence

FACE_SIZE_M = (0.15, 0.20)
"""Width and height (metres) of the face box drawn around a mouth where the corpus has no face boxes
(AV3T's face model)."""


class SequenceView(Sequence):
    """Frames [first, last] (0-based, inclusive) of each camera in `ranges` of `base`.

    times: per camera, seconds on the audio clock of the underlying frames (F,) replacing
    `base.frame_times` (e.g. a published audio lag); default the base's. face_boxes_from_mouth: where a
    person's face box is unknown on a frame and its 3D mouth is known, use a box of `FACE_SIZE_M` at the
    mouth's depth centred on the projected mouth (for corpora without face boxes, such as CAV3D).
    `info`: the base's `info` (if any), for callers to add to.
    """

    def __init__(self, base: Sequence, ranges: Mapping[str, tuple[int, int]],
                 times: Mapping[str, np.ndarray] | None = None, face_boxes_from_mouth: bool = False) -> None:
        self.base, self.name, self.rig, self.audio = base, base.name, base.rig, base.audio
        self.cameras = list(ranges)
        self.ranges: dict[str, tuple[int, int]] = {}
        self._times: dict[str, np.ndarray] = {}
        for cam, (first, last) in ranges.items():
            clock = np.asarray((times or {}).get(cam, base.frame_times(cam)), dtype=np.float64)
            if len(clock) != base.num_frames(cam):
                raise ValueError(f"times[{cam!r}]: expected {base.num_frames(cam)} frame times, got {len(clock)}")
            if not 0 <= first <= last < len(clock):
                raise ValueError(f"ranges[{cam!r}]: frames {first}..{last} are not within the "
                                 f"{len(clock)} frames of {base.name} {cam}")
            self.ranges[cam] = (int(first), int(last))
            self._times[cam] = clock[first:last + 1]
        self.face_boxes_from_mouth = face_boxes_from_mouth
        self.info = dict(getattr(base, "info", {}))
        self._truth: dict[str, dict[str, GroundTruth]] = {}

    def frame_times(self, cam: str) -> np.ndarray:
        return self._times[self._camera(cam)]

    def frame(self, cam: str, index: int) -> np.ndarray:
        first, last = self.ranges[self._camera(cam)]
        if not 0 <= index <= last - first:
            raise IndexError(f"{self.name} {cam}: frame {index} outside the view's {last - first + 1} frames")
        return self.base.frame(cam, first + index)

    def truth(self, cam: str) -> dict[str, GroundTruth]:
        if cam not in self._truth:
            first, last = self.ranges[self._camera(cam)]
            rows = slice(first, last + 1)
            self._truth[cam] = {p: self._sliced(cam, g, rows) for p, g in self.base.truth(cam).items()}
        return self._truth[cam]

    def close(self) -> None:
        self.base.close()

    def _camera(self, cam: str) -> str:
        if cam not in self.ranges:
            raise KeyError(f"{self.name}: no camera {cam!r} in the view; cameras: {', '.join(self.cameras)}")
        return cam

    def _sliced(self, cam: str, g: GroundTruth, rows: slice) -> GroundTruth:
        box = g.face_box[rows].copy()
        if self.face_boxes_from_mouth:
            box = _mouth_boxes(self.rig.cameras[cam], g.mouth3d[rows], g.mouth2d[rows], box)
        return GroundTruth(g.mouth3d[rows], g.mouth2d[rows], box, g.visible[rows], g.speaking[rows])


def _mouth_boxes(camera, mouth3d: np.ndarray, mouth2d: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Fill unknown face boxes (F, 4) with `FACE_SIZE_M` boxes centred on the mouth pixel at its depth."""
    fill = ~np.isfinite(boxes).all(-1) & np.isfinite(mouth3d).all(-1) & np.isfinite(mouth2d).all(-1)
    if fill.any():
        depth = np.asarray(camera.depth(mouth3d[fill]), dtype=np.float64)
        K = camera.K.detach().numpy()
        with np.errstate(divide="ignore", invalid="ignore"):
            w, h = K[0, 0] * FACE_SIZE_M[0] / depth, K[1, 1] * FACE_SIZE_M[1] / depth
        ok = depth > 0
        centre = mouth2d[fill]
        filled = np.stack([centre[:, 0] - w / 2, centre[:, 1] - h / 2, w, h], -1)
        boxes[np.flatnonzero(fill)[ok]] = filled[ok]
    return boxes
