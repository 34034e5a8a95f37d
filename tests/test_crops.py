"""Crops: one integer origin, exact back-mapping, mean-colour padding, templates with replicated edges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stnet.crops import crop_origin, cut, mean_colour, replicated, search_crop, template


def test_crop_maps_back_exactly():
    img = np.arange(288 * 360 * 3, dtype=np.int64).reshape(288, 360, 3)
    crop, (ox, oy) = search_crop(img, (100.4, 50.6))
    assert crop.shape == (120, 120, 3)
    assert (ox, oy) == (40, -9)
    for cy, cx in [(20, 0), (119, 119), (60, 60)]:
        assert np.array_equal(crop[cy, cx], img[cy + oy, cx + ox])


@given(u=st.floats(-200, 560), v=st.floats(-200, 490))
def test_padding_is_mean_colour_and_inside_is_image(u, v):
    g = np.random.default_rng(0)
    img = g.integers(0, 256, (288, 360, 3), dtype=np.uint8)
    crop, (ox, oy) = search_crop(img, (u, v))
    mean = np.round(img.reshape(-1, 3).mean(0)).astype(np.uint8)
    ys, xs = np.mgrid[0:120, 0:120]
    inside = (xs + ox >= 0) & (xs + ox < 360) & (ys + oy >= 0) & (ys + oy < 288)
    assert (crop[~inside] == mean).all()
    assert np.array_equal(crop[inside], img[(ys + oy)[inside], (xs + ox)[inside]])
    assert abs(ox + 60 - u) <= 0.5 and abs(oy + 60 - v) <= 0.5


@given(channels=st.integers(1, 5), dtype=st.sampled_from([np.uint8, np.uint16, np.int16, np.float32]),
       seed=st.integers(0, 2**16))
def test_mean_colour_equals_numpy(channels, dtype, seed):
    """cv2.mean's fast path (integer images of 1-4 channels) gives numpy's mean to the last bit."""
    g = np.random.default_rng(seed)
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
    img = (g.integers(info.min, info.max, (37, 53, channels), endpoint=True) if info else
           g.standard_normal((37, 53, channels))).astype(dtype)
    view = img[:, ::-1]  # a non-contiguous view
    expected = view.reshape(-1, channels).mean(0)
    got = mean_colour(view)
    assert got.shape == (channels,) and np.array_equal(got, expected)


def test_template_shape_and_content():
    img = np.zeros((288, 360, 3), dtype=np.uint8)
    img[100:140, 200:230] = 255  # a 30x40 white face
    t = template(img, (200, 100, 30, 40))
    assert t.shape == (127, 127, 3)
    assert t[63, 63].tolist() == [255, 255, 255]
    assert t[63, 2].max() < 255  # the square is 40 wide: the sides are background


@given(x=st.integers(-150, 500), y=st.integers(-150, 430), size=st.integers(1, 130))
def test_template_window_outside_the_image_repeats_the_nearest_pixel(x, y, size):
    """Each pixel of the window is the image pixel at its coordinates clipped into the image (a plain
    loop's oracle); a window that misses the image is the mean colour."""
    img = np.random.default_rng(1).integers(0, 256, (288, 360, 3), dtype=np.uint8)
    window = replicated(img, (x, y), size)
    assert window.shape == (size, size, 3)
    if x + size <= 0 or y + size <= 0 or x >= 360 or y >= 288:
        assert (window == np.round(mean_colour(img)).astype(np.uint8)).all()
        return
    rows = np.clip(np.arange(y, y + size), 0, 287)
    cols = np.clip(np.arange(x, x + size), 0, 359)
    assert np.array_equal(window, img[rows][:, cols])


def test_bad_input():
    with pytest.raises(ValueError, match="centre"):
        crop_origin((np.nan, 1.0), 120)
    with pytest.raises(ValueError, match="box"):
        template(np.zeros((10, 10, 3), np.uint8), (1, 1, 0, 5))
    with pytest.raises(ValueError, match="image"):
        cut(np.zeros((10, 10)), (0, 0), 4)
