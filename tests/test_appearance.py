"""Colour histograms (`stnet.appearance`): the bins against plain HSV rules, box histograms against a plain
count, a box's own histogram against the whole frame's, and the clothing box under a face."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stnet.appearance import BODY_BELOW, BODY_HEIGHT, BODY_WIDTH, ColourBins, bhattacharyya, body_box, box_histograms
from stnet.baselines.pf import PFConfig, colour_bins


def test_histograms_are_the_plain_count_and_bins_split_dark_from_colour():
    bins_of = ColourBins()
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    frame[:10] = 0  # dark rows: value bin 0
    frame[10:20, :10] = (255, 0, 0)  # pure red: hue 0, full saturation
    bins = bins_of.of(frame)
    n_hs = bins_of.hue_bins * bins_of.sat_bins
    assert (bins[:10] == n_hs).all()
    assert (bins[10:20, :10] == bins_of.sat_bins - 1).all()
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV).astype(int)  # every pixel by the rule, one at a time
    for (y, x), b in np.ndenumerate(bins):
        h, s, v = hsv[y, x]
        coloured = s >= 0.1 * 255 and v >= 0.2 * 255
        assert b == (min(h * 10 // 180, 9) * 10 + min(s * 10 // 256, 9) if coloured else 100 + min(v * 10 // 256, 9))
    boxes = np.array([[3.0, 5.0, 20.0, 12.0], [45.0, 30.0, 20.0, 20.0], [60.0, 0.0, 5.0, 5.0], [np.nan, 0, 4, 4]])
    hist = box_histograms(bins, boxes, bins_of.count)
    expected = np.bincount(bins[5:17, 3:23].ravel(), minlength=hist.shape[1]) / 240
    np.testing.assert_allclose(hist[0], expected)
    clipped = bins[30:40, 45:50].ravel()  # the part inside the image
    np.testing.assert_allclose(hist[1], np.bincount(clipped, minlength=hist.shape[1]) / clipped.size)
    assert not hist[2:].any()  # outside the image, not finite: no pixels
    np.testing.assert_allclose(bhattacharyya(hist[:2], hist[0]), [1.0, bhattacharyya(hist[1], hist[0])])
    assert bhattacharyya(hist[0], hist[0]) == pytest.approx(1.0)
    config = PFConfig(hue_bins=6, sat_bins=4, val_bins=3, min_saturation=0.3)  # the filter's bins are these
    np.testing.assert_array_equal(colour_bins(frame, config), ColourBins(6, 4, 3, 0.3, 0.2).of(frame))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.tuples(*(st.floats(-30.0, 70.0),) * 2, *(st.floats(0.0, 40.0),) * 2))
def test_a_box_histogram_equals_the_whole_frames_to_the_last_bit(seed, box):
    frame = np.random.default_rng(seed).integers(0, 256, (30, 45, 3), dtype=np.uint8)
    bins_of = ColourBins()
    whole = box_histograms(bins_of.of(frame), np.array([box]), bins_of.count)[0]
    np.testing.assert_array_equal(bins_of.histogram(frame, box), whole)


def test_the_clothes_box_lies_under_the_face():
    x, y, w, h = body_box((100.0, 50.0), 20.0)
    assert (x + w / 2, y) == (100.0, 50.0 + BODY_BELOW * 20.0)
    assert (w, h) == pytest.approx((BODY_WIDTH * 20.0, BODY_HEIGHT * 20.0))
    assert y > 50.0 + 10.0  # below the face box (half a side under its centre)
