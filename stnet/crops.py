"""Search crops and templates cut from video frames: a search crop has the frame's mean colour outside
the image, a template its own edge pixels carried outwards.

One integer origin per crop, for the pixels and for positions (the reference code mixed float and rounded
origins; docs/decisions.md, B11, B12): the crop of size S at centre c covers image
pixels [o, o + S) with o = floor(c - S/2 + 0.5), and a position p in crop pixels is p + o in the image.

Templates of a face at the image edge (a person walking in) are filled by replicating the image's
border pixels rather than with the mean colour the reference code uses: a flat block of mean colour
made most of such a template, and the tracker took the person's torso for the face (docs/tracker.md).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

SEARCH_SIZE = 120
TEMPLATE_SIZE = 127

ImageBox = tuple[float, float, float, float]
"""A box in an image, (x, y, w, h) pixels: top-left corner (0-based), width, height."""


def box_centre(box: ImageBox) -> tuple[float, float]:
    """The centre (u, v) px of `box` (x, y, w, h)."""
    return box[0] + box[2] / 2, box[1] + box[3] / 2


def crop_centre(size: int) -> float:
    """The centre px of a `size` crop in its own 0-based coordinates (both axes): (size − 1) / 2."""
    return (size - 1) / 2


def crop_origin(centre: tuple[float, float], size: int) -> tuple[int, int]:
    """Integer top-left (x, y) of the `size` crop centred on `centre` (u, v) pixels."""
    u, v = centre
    if not (math.isfinite(u) and math.isfinite(v)):
        raise ValueError(f"centre: expected finite pixel coordinates, got {centre}")
    return math.floor(u - size / 2 + 0.5), math.floor(v - size / 2 + 0.5)


def mean_colour(image: np.ndarray) -> np.ndarray:
    """The mean colour (C,) float64 of `image` (H, W, C), numpy's mean to the last bit. Integer images of
    up to 4 channels and 16 bits sum through `cv2.sumElems` (exact integer sums, then one division, as
    numpy; about 100 times faster than its strided reduction on a 360 x 288 frame); others through numpy."""
    if np.issubdtype(image.dtype, np.integer) and image.dtype.itemsize <= 2 and 1 <= image.shape[2] <= 4:
        sums = cv2.sumElems(np.ascontiguousarray(image))[:image.shape[2]]
        return np.array(sums) / (image.shape[0] * image.shape[1])
    return image.reshape(-1, image.shape[2]).mean(0)


def cut(image: np.ndarray, origin: tuple[int, int], size: int, fill: np.ndarray | None = None) -> np.ndarray:
    """The (size, size, C) window of `image` (H, W, C) at integer `origin` (x, y); pixels outside the image
    take `fill` (default: the frame's `mean_colour`, computed only when the window leaves the image)."""
    if image.ndim != 3:
        raise ValueError(f"image: expected (H, W, C), got shape {image.shape}")
    h, w = image.shape[:2]
    x0, y0 = origin
    if x0 >= 0 and y0 >= 0 and x0 + size <= w and y0 + size <= h:
        return image[y0:y0 + size, x0:x0 + size].copy()
    fill = mean_colour(image) if fill is None else fill
    out = np.empty((size, size, image.shape[2]), dtype=image.dtype)
    out[:] = np.round(fill).astype(image.dtype) if np.issubdtype(image.dtype, np.integer) else fill
    xs, ys = max(0, x0), max(0, y0)
    xe, ye = min(w, x0 + size), min(h, y0 + size)
    if xs < xe and ys < ye:
        out[ys - y0:ye - y0, xs - x0:xe - x0] = image[ys:ye, xs:xe]
    return out


def search_crop(image: np.ndarray, centre: tuple[float, float], size: int = SEARCH_SIZE
                ) -> tuple[np.ndarray, tuple[int, int]]:
    """The search region around `centre`: (crop (size, size, 3), origin (x, y))."""
    origin = crop_origin(centre, size)
    return cut(image, origin, size), origin


def replicated(image: np.ndarray, origin: tuple[int, int], size: int) -> np.ndarray:
    """The (size, size, C) window of `image` (H, W, C) at integer `origin` (x, y), the pixels outside the
    image taken from the nearest image pixel (`cv2.BORDER_REPLICATE`); the frame's mean colour where the
    window holds no image pixel at all."""
    h, w = image.shape[:2]
    x0, y0 = origin
    xs, ys, xe, ye = max(0, x0), max(0, y0), min(w, x0 + size), min(h, y0 + size)
    if not (xs < xe and ys < ye):
        return cut(image, origin, size)
    inner = np.ascontiguousarray(image[ys:ye, xs:xe])
    return cv2.copyMakeBorder(inner, ys - y0, y0 + size - ye, xs - x0, x0 + size - xe, cv2.BORDER_REPLICATE)


def template(image: np.ndarray, box: ImageBox, size: int = TEMPLATE_SIZE,
             context: float = 1.0) -> np.ndarray:
    """The target template: the square of side context x max(w, h) centred on `box` (x, y, w, h), its
    part outside the image filled with the image's edge pixels (`replicated`), resized bilinearly to
    (size, size, 3). context = 1: no margin (the reference); use the model configuration's
    `template_context`."""
    x, y, w, h = box
    if not (w > 0 and h > 0):
        raise ValueError(f"box: expected width and height > 0, got {box}")
    if not context > 0:
        raise ValueError(f"context: expected a factor > 0, got {context}")
    if image.ndim != 3:
        raise ValueError(f"image: expected (H, W, C), got shape {image.shape}")
    side = max(1, round(context * max(w, h)))
    square = replicated(image, crop_origin((x + w / 2, y + h / 2), side), side)
    return cv2.resize(square, (size, size), interpolation=cv2.INTER_LINEAR)
