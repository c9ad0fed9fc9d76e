"""The panorama figures: 2:1 display scaling, seam-aware tracks, the novel-view
tint, sparse panoramas kept visible, and RGB order in and out."""

import numpy as np
import pytest
from jaxtyping import TypeCheckError

from pastel_core.viz.palette import NOVEL_RGB, TRAJECTORY_RGB, UNOBSERVED_RGB
from pastel_core.viz.panorama_figure import TrajectoryOverlay, panorama_coverage_figure, panorama_rgb_figure
from tests.helpers.production import error_without_type_hooks

BG = np.array(UNOBSERVED_RGB)


def _near(img: np.ndarray, col: int, row: int, colour, radius: int = 2, tol: int = 12) -> bool:
    """Whether some pixel within ``radius`` of (col, row) has ``colour`` (per channel within ``tol``)."""
    patch = img[max(0, row - radius):row + radius + 1, max(0, col - radius):col + radius + 1].astype(int)
    return bool((np.abs(patch - np.array(colour)).max(-1) <= tol).any())


def _overlay(track_uv, start_uv=None, direction=(0.0, 0.0), label="m=1") -> TrajectoryOverlay:
    return TrajectoryOverlay(direction, start_uv, np.asarray(track_uv, np.float64), label)


@pytest.mark.parametrize("pano_hw", [(64, 128), (256, 256)])
def test_shapes_and_dtypes(pano_hw):
    h, w = pano_hw
    pano = np.zeros((h, w, 3), np.uint8)
    pano[h // 3, w // 5] = (200, 100, 50)
    overlays = [_overlay([[10.0, 20.0], [30.0, 25.0]], (10.0, 20.0), (1.0, 0.0))]
    rgb = panorama_rgb_figure(pano, [np.array([[5, 5], [40, 5], [40, 30]], np.int32)], overlays, 512, "t")
    cov = panorama_coverage_figure(np.ones((h, w), np.uint16), np.zeros((7, 9), bool), overlays, 512, "t")
    for fig in (rgb, cov):
        assert fig.shape == (256, 512, 3) and fig.dtype == np.uint8
    assert panorama_rgb_figure(pano, [], []).shape == (512, 1024, 3)
    assert panorama_coverage_figure(np.zeros((h, w), np.uint16), None, []).shape == (512, 1024, 3)


@pytest.mark.parametrize("pano_hw", [(400, 400), (200, 400)])
def test_start_point_lands_at_the_scaled_pixel(pano_hw):
    """Shown at 800 x 400 (2:1), a 400 x 400 panorama scales u by 2 and v by 1; a 200 x 400 one both by 2."""
    h, w = pano_hw
    pano = np.zeros((h, w, 3), np.uint8)
    start = (123.4, 0.3 * h)
    overlays = [_overlay([[50.0, 20.0], [60.0, 20.0]], start)]
    fig = panorama_rgb_figure(pano, [], overlays, out_width=800)
    col, row = int(start[0] * 800 / w), int(start[1] * 400 / h)
    assert _near(fig, col, row, TRAJECTORY_RGB[0], tol=0)
    assert not _near(fig, int(start[0]), row, TRAJECTORY_RGB[0], radius=6)  # u is scaled too


def test_track_across_the_seam_leaves_the_middle_empty():
    w, h = 400, 200
    pano = np.zeros((h, w, 3), np.uint8)
    u = np.linspace(380.0, 420.0, 9) % w  # crosses u = W once, from 380 to 20
    overlays = [_overlay(np.stack([u, np.full(9, 50.0)], 1))]
    fig = panorama_rgb_figure(pano, [], overlays, out_width=800)
    row = 100  # v = 50 at sy = 2
    assert _near(fig, 790, row, TRAJECTORY_RGB[0]) and _near(fig, 10, row, TRAJECTORY_RGB[0])
    middle = fig[row - 3:row + 4, 150:650].astype(int)
    assert not (np.abs(middle - np.array(TRAJECTORY_RGB[0])).max(-1) <= 40).any()


def test_coverage_tints_novel_pixels_and_nothing_else():
    w, h = 400, 200
    count = np.zeros((h, w), np.uint16)
    count[60:140, 40:120] = 5
    novel = np.zeros((50, 100), bool)  # another resolution: figure pixel = 8 x 8 of these
    novel[10:20, 60:80] = True  # figure rows 80..160, columns 480..640
    tinted = panorama_coverage_figure(count, novel, [], out_width=800)
    plain = panorama_coverage_figure(count, np.zeros_like(novel), [], out_width=800)
    inside = tinted[82:158, 482:638].astype(int)
    assert (np.abs(inside - (0.4 * BG + 0.6 * np.array(NOVEL_RGB))).max(-1) <= 3).mean() > 0.95
    outside = np.ones((400, 800), bool)
    outside[78:162, 478:642] = False
    assert np.array_equal(tinted[outside], plain[outside])


def test_novel_pixel_survives_shrinking():
    """A single novel pixel of a panorama larger than the figure is still tinted."""
    novel = np.zeros((800, 1600), bool)
    novel[301, 1101] = True  # figure pixel (row 150, column 550); nearest would pick [300, 1100]
    fig = panorama_coverage_figure(np.zeros((200, 400), np.uint16), novel, [], out_width=800)
    assert fig[150, 550, 0] > BG[0] + 60 and fig[150, 550, 2] > BG[2] + 60 and fig[150, 550, 1] <= BG[1]


def test_sparse_points_stay_visible_when_shrinking():
    pano = np.zeros((2048, 2048, 3), np.uint8)
    pano[801, 777] = (255, 255, 255)  # one observed point; the figure shrinks 2 x 4
    fig = panorama_rgb_figure(pano, [], [], out_width=1024)
    assert fig[200, 388].min() > 200
    assert np.array_equal(fig[300, 100], BG)


def test_rgb_order_is_kept():
    red = np.zeros((100, 200, 3), np.uint8)
    red[..., 0] = 255
    fig = panorama_rgb_figure(red, [], [], out_width=400)
    assert np.array_equal(fig[40, 60], [255, 0, 0])
    count = np.full((100, 200), 9, np.uint16)  # max count: viridis' yellow end, (253, 231, 37) in RGB
    cov = panorama_coverage_figure(count, None, [], out_width=400)
    assert cov[40, 60, 0] > 200 and cov[40, 60, 2] < 80


def test_footprint_edges_are_drawn_light_and_thin():
    pano = np.zeros((200, 400, 3), np.uint8)
    square = np.array([[100, 50], [300, 50], [300, 150], [100, 150]], np.int32)  # (col, row) pixels
    fig = panorama_rgb_figure(pano, [square], [], out_width=800)
    edge_row = 101  # row 50's centre, v = 50.5, at sy = 2
    assert fig[edge_row - 1:edge_row + 2, 300].astype(int).sum(-1).max() > BG.sum() + 60
    assert np.array_equal(fig[150, 300], BG)


def test_wrong_shapes_raise():
    with pytest.raises(TypeCheckError, match="pano_rgb"):  # the annotations (checked at run time in the suite)
        panorama_rgb_figure(np.zeros((10, 20, 3), np.uint8)[..., :2], [], [])
    error = error_without_type_hooks("""
        import numpy as np
        from pastel_core.viz.panorama_figure import panorama_rgb_figure
        panorama_rgb_figure(np.zeros((10, 20, 2), np.uint8), [], [])
    """)  # what a user gets
    assert error["type"] == "ShapeError" and "pano_rgb" in error["message"], error
    with pytest.raises(ValueError, match="out_width"):
        panorama_rgb_figure(np.zeros((10, 20, 3), np.uint8), [], [], out_width=10)
