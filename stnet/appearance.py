"""Colour appearance: HSV histograms of image boxes compared by the Bhattacharyya coefficient (Pérez et al.,
"Color-based probabilistic tracking", ECCV 2002), and the clothing box under a face.

The particle filter `pf` scores face boxes with them; the STNet tracker tells people apart by the colour
of their clothes (`TrackerConfig.colour_margin`), which stays the same when a face turns away or changes
scale, where the template match does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ColourBins:
    """The histogram's bins: hue x saturation bins for pixels with at least `min_saturation` and
    `min_value` (0-1), `val_bins` value bins for the others (grey, dark)."""

    hue_bins: int = 10
    sat_bins: int = 10
    val_bins: int = 10
    min_saturation: float = 0.1
    min_value: float = 0.2

    @property
    def count(self) -> int:
        """The number of bins."""
        return self.hue_bins * self.sat_bins + self.val_bins

    def of(self, frame: np.ndarray) -> np.ndarray:
        """The bin of every pixel of an RGB frame (H, W, 3) uint8 -> (H, W) int64."""
        hsv = cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2HSV)  # H in [0, 180), S, V in [0, 255]
        h, s, v = (hsv[..., i].astype(np.int64) for i in range(3))
        hs = np.minimum(h * self.hue_bins // 180, self.hue_bins - 1) * self.sat_bins \
            + np.minimum(s * self.sat_bins // 256, self.sat_bins - 1)
        dark = self.hue_bins * self.sat_bins + np.minimum(v * self.val_bins // 256, self.val_bins - 1)
        coloured = (s >= self.min_saturation * 255) & (v >= self.min_value * 255)
        return np.where(coloured, hs, dark)

    def histogram(self, image: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
        """The normalised histogram (count,) of the RGB `image` (H, W, 3) uint8 inside `box` (x, y, w, h) px,
        binning only the box's pixels (`box_histograms` of `of(image)`, to the last bit); all zeros where
        the box is not finite or holds no pixel of the image."""
        (x0, y0, x1, y1), = _pixel_ranges(np.array([box], dtype=float), image.shape[1], image.shape[0])
        if x1 <= x0 or y1 <= y0:
            return np.zeros(self.count)
        whole = np.array([[0.0, 0.0, x1 - x0, y1 - y0]])
        return box_histograms(self.of(image[y0:y1, x0:x1]), whole, self.count)[0]


def box_histograms(bins: np.ndarray, boxes: np.ndarray, n_bins: int) -> np.ndarray:
    """Normalised histograms (N, n_bins) of `bins` (H, W) inside boxes (N, 4) (x, y, w, h) px; a box that
    is not finite or holds no pixel of the image gets an all-zero row."""
    out = np.zeros((len(boxes), n_bins))
    for i, (x0, y0, x1, y1) in enumerate(_pixel_ranges(boxes, bins.shape[1], bins.shape[0])):
        if x1 > x0 and y1 > y0:
            patch = bins[y0:y1, x0:x1].ravel()
            out[i] = np.bincount(patch, minlength=n_bins) / patch.size
    return out


def _pixel_ranges(boxes: np.ndarray, width: int, height: int) -> list[tuple[int, int, int, int]]:
    """The pixel ranges [x0, x1) x [y0, y1) of boxes (N, 4) (x, y, w, h) px, rounded and clipped to the
    image; (0, 0, 0, 0) for a box that is not finite."""
    with np.errstate(invalid="ignore"):
        x0 = np.clip(np.round(boxes[:, 0]), 0, width)
        y0 = np.clip(np.round(boxes[:, 1]), 0, height)
        x1 = np.clip(np.round(boxes[:, 0] + boxes[:, 2]), 0, width)
        y1 = np.clip(np.round(boxes[:, 1] + boxes[:, 3]), 0, height)
    finite = np.isfinite(boxes).all(1)
    return [(int(x0[i]), int(y0[i]), int(x1[i]), int(y1[i])) if finite[i] else (0, 0, 0, 0)
            for i in range(len(boxes))]


def bhattacharyya(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Bhattacharyya coefficients (...,) of histograms p (..., B) and q (B,): 1 identical, 0 disjoint."""
    return np.sqrt(p * q).sum(-1)


BODY_BELOW = 0.8
"""The clothing box's top edge lies this many face sides below the face centre."""
BODY_WIDTH, BODY_HEIGHT = 1.2, 3.0
"""The clothing box's width and height, in face sides (centred under the face): torso and legs, chosen on
validation scenes (docs/tracker.md, "Identity by the colour of the clothes")."""


def body_box(centre: tuple[float, float], side: float) -> tuple[float, float, float, float]:
    """The box (x, y, w, h) px of the clothes under a face of side `side` px centred at `centre` (u, v) px."""
    u, v = centre
    return (u - BODY_WIDTH * side / 2, v + BODY_BELOW * side, BODY_WIDTH * side, BODY_HEIGHT * side)
