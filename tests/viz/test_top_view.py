"""The top view: equal-aspect fit, y up, the centre marker, scale bar lengths."""

import math

import numpy as np
import pytest

from pastel_core.viz.palette import CENTRE_RGB, TRAJECTORY_RGB
from pastel_core.viz.top_view import _MARGIN, round_length, top_view_figure


def _ring(centre, radius, n):
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    pts = np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], 1)
    return pts, (np.asarray(centre) - pts) / radius  # cameras on a ring looking inwards


def _near(img: np.ndarray, col: int, row: int, colour, radius: int = 2) -> bool:
    patch = img[row - radius:row + radius + 1, col - radius:col + radius + 1]
    return bool(np.all(patch == np.array(colour, np.uint8), axis=-1).any())


def _pixels_of(img: np.ndarray, colour) -> np.ndarray:
    rows, cols = np.nonzero(np.all(img == np.array(colour, np.uint8), axis=-1))
    return np.stack([cols, rows], 1)


def test_shape_and_dtype():
    cams, fwd = _ring((0.0, 0.0), 1.0, 12)
    fig = top_view_figure(cams, fwd, [cams[:3] * 1.2], ["m=1"], (0.0, 0.0), size_px=300, title="t",
                          extra_points_xy=np.random.default_rng(0).normal(size=(500, 2)))
    assert fig.shape == (300, 300, 3) and fig.dtype == np.uint8


def test_centre_marker_sits_in_the_middle_of_a_symmetric_layout():
    centre = (2.0, -1.0)
    cams, fwd = _ring(centre, 1.5, 16)
    trajs = [np.array([[2.0 + 1.5, -1.0], [2.0 + 1.8, -1.0]]), np.array([[2.0 - 1.5, -1.0], [2.0 - 1.8, -1.0]])]
    fig = top_view_figure(cams, fwd, trajs, ["a", "b"], centre, size_px=800)
    patch = fig[397:403, 397:403].astype(int)
    assert (np.abs(patch - np.array(CENTRE_RGB)).max(-1) <= 10).sum() >= 6
    assert fig[400, 400 + 60].min() > 200  # only the arms of the cross, not a blob (paper white nearby)


def test_y_points_up_and_x_right():
    """Cameras on a ring of radius 2 bound the fit to [-2, 2]^2: 504 px (600 less 8% margins) per 4 m."""
    centre = (0.0, 0.0)
    cams, fwd = _ring(centre, 2.0, 8)
    up = np.array([[0.0, 0.0], [0.0, 0.5], [0.0, 1.5]])
    right = np.array([[0.0, 0.0], [0.5, 0.0], [1.5, 0.0]])
    fig = top_view_figure(cams, fwd, [up, right], ["up", "right"], centre, size_px=600)
    px_per_m = 600 * (1 - 2 * _MARGIN) / 4.0
    reach = int(round(1.5 * px_per_m))  # 189 px
    for colour, end, mirror in ((TRAJECTORY_RGB[0], (300, 300 - reach), (300, 300 + reach)),
                                (TRAJECTORY_RGB[1], (300 + reach, 300), (300 - reach, 300))):
        assert _near(fig, *end, colour)
        assert not _near(fig, *mirror, colour, radius=6)


def test_far_scene_points_do_not_shrink_the_cameras():
    cams, fwd = _ring((0.0, 0.0), 1.0, 8)
    rng = np.random.default_rng(0)
    points = np.concatenate([rng.normal(size=(1000, 2)) * 0.5, [[500.0, 500.0]]])
    fig = top_view_figure(cams, fwd, [cams[:2]], ["m=1"], (0.0, 0.0), size_px=400, extra_points_xy=points)
    ends = _pixels_of(fig, TRAJECTORY_RGB[0])
    assert np.ptp(ends[:, 0]) > 40  # the trajectory spans a visible length


def test_labels_must_match_trajectories():
    cams, fwd = _ring((0.0, 0.0), 1.0, 4)
    with pytest.raises(ValueError, match="labels"):
        top_view_figure(cams, fwd, [cams], [], (0.0, 0.0))


@pytest.mark.parametrize(("target", "expected"), [(0.37, 0.2), (1.3, 1.0), (7.0, 5.0), (0.05, 0.05), (20.0, 20.0)])
def test_round_length(target, expected):
    assert round_length(target) == pytest.approx(expected)
