"""Drawing primitives: legend placement, text colour order, the palette."""

import numpy as np

from pastel_core.viz import draw
from pastel_core.viz.palette import CAMERA_RGB, NOVEL_RGB, TRAJECTORY_RGB, trajectory_rgb


def test_emptiest_corner_avoids_the_busy_ones():
    cost = np.ones((100, 200), np.float32)
    cost[60:, :100] = 0.0  # only the bottom-left is empty
    assert draw.emptiest_corner(cost, 50, 30, 5) == (5, 100 - 5 - 30)


def test_text_writes_the_colour_given():
    img = np.zeros((40, 120, 3), np.uint8)
    draw.text(img, "m=1", (5.0, 30.0), (255, 0, 0), 0.8, halo=None)
    assert img[..., 0].max() == 255 and img[..., 2].max() == 0


def test_palette_is_distinct_and_cycles():
    assert len(set(TRAJECTORY_RGB)) == len(TRAJECTORY_RGB)
    assert NOVEL_RGB not in TRAJECTORY_RGB and CAMERA_RGB not in TRAJECTORY_RGB
    assert trajectory_rgb(len(TRAJECTORY_RGB)) == TRAJECTORY_RGB[0]
