"""Which frames ``render`` exports as 3DGS PLY (``OUT/exports/frames/<t>.ply``): none by default, the
listed ones, every n-th, never one outside the scene."""

from pastel_core.render.stage import RenderConfig, export_frame_indices


def test_no_frame_by_default():
    assert export_frame_indices(RenderConfig(), 48) == []


def test_listed_and_every_nth_frames_within_the_scene():
    assert export_frame_indices(RenderConfig(export_every=1), 3) == [0, 1, 2]
    assert export_frame_indices(RenderConfig(export_every=4, export_frames=(5, 9, -1, 48)), 10) == [0, 4, 5, 8, 9]
