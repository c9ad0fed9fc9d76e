"""The report's picture sizing and side-by-side videos, on cases worked by hand."""

import numpy as np
import pytest

from pastel_core.report.media import GAP_PX, display_size, for_display, side_by_side


def test_small_images_grow_by_a_whole_factor_and_large_ones_shrink_to_the_width():
    assert display_size(24, 32) == (96, 128)  # x4: the first whole factor reaching 96 px
    assert display_size(25, 32) == (100, 128)  # x4 (x3 would be 75)
    assert display_size(96, 128) == (96, 128)
    assert display_size(360, 480) == (300, 400)  # shrunk to the 400 px width
    assert display_size(360, 480, max_width=240) == (180, 240)


def test_enlarging_repeats_pixels_exactly():
    image = np.random.default_rng(0).integers(0, 256, (3, 4, 3), dtype=np.uint8)
    big = for_display(image, (9, 12))
    np.testing.assert_array_equal(big, np.repeat(np.repeat(image, 3, axis=0), 3, axis=1))


def test_side_by_side_places_each_video_after_a_white_gap():
    a = np.zeros((2, 3, 4, 3), np.uint8)
    b = np.full((2, 3, 4, 3), 100, np.uint8)
    b[1] = 200
    out = side_by_side([a, b], (6, 8))
    assert out.shape == (2, 6, 8 + GAP_PX + 8, 3)
    assert (out[:, :, :8] == 0).all() and (out[:, :, 8:8 + GAP_PX] == 255).all()
    assert (out[0, :, 8 + GAP_PX:] == 100).all() and (out[1, :, 8 + GAP_PX:] == 200).all()
    with pytest.raises(ValueError, match="one length"):
        side_by_side([a, b[:1]], (6, 8))
