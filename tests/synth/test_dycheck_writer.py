"""The DyCheck writer's conversions, pinned to known values."""

import numpy as np
import pytest
import torch

from pastel_core.fileio import dycheck_writer as writer
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.convert import cam_from_world_from_nerfies, intrinsics_from_nerfies
from pastel_core.geometry.se3 import axis_angle_to_rotmat, look_at, make_transform


def test_nerfies_camera_pinned():
    # Camera at (1, 2, 3) looking along world +z, image up = world +y (y-up world).
    cam_from_world = look_at(
        torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64),
        torch.tensor([1.0, 2.0, 4.0], dtype=torch.float64),
        torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64),
    )
    cam = writer.nerfies_camera(cam_from_world, intrinsics_matrix(60.0, 60.0, 31.5, 23.5), 64, 48)
    assert cam["position"] == pytest.approx([1.0, 2.0, 3.0])
    assert np.array(cam["orientation"]) == pytest.approx(np.array([[-1, 0, 0], [0, -1, 0], [0, 0, 1]]))
    assert cam["principal_point"] == [32.0, 24.0] and cam["focal_length"] == 60.0
    assert cam["image_size"] == [64, 48]


def test_nerfies_camera_round_trips_through_reader():
    rot = axis_angle_to_rotmat(torch.tensor([0.3, -1.2, 0.4], dtype=torch.float64))
    cam_from_world = make_transform(rot, torch.tensor([0.5, -0.2, 2.0], dtype=torch.float64))
    K = intrinsics_matrix(50.0, 50.0, 30.2, 21.7)
    cam = writer.nerfies_camera(cam_from_world, K, 64, 48)
    back = cam_from_world_from_nerfies(torch.tensor(cam["orientation"]), torch.tensor(cam["position"]))
    assert torch.allclose(back, cam_from_world, atol=1e-12)
    K_back = intrinsics_from_nerfies(cam["focal_length"], tuple(cam["principal_point"]))
    assert torch.allclose(K_back, K, atol=1e-12)


def test_nerfies_camera_rejects_non_square_pixels():
    with pytest.raises(ValueError, match="square pixels"):
        writer.nerfies_camera(torch.eye(4, dtype=torch.float64), intrinsics_matrix(50.0, 51.0, 1.0, 1.0), 4, 4)


def test_downscale_depth_mean_and_edges():
    depth = np.array(
        [[2.0, 2.0, 1.0, 3.0], [2.0, 2.02, 1.0, 1.0], [0.0, 1.0, 5.0, 5.05], [1.0, 1.0, 5.0, 5.0]],
        dtype=np.float32,
    )
    half = writer.downscale_depth(depth)
    assert half.dtype == np.float32 and half.shape == (2, 2)
    assert half[0, 0] == pytest.approx(np.mean([2.0, 2.0, 2.0, 2.02]), rel=1e-6)  # ratio 1.01
    assert half[0, 1] == 0.0  # ratio 3: a depth edge
    assert half[1, 0] == 0.0  # an invalid pixel
    assert half[1, 1] == pytest.approx(5.0125, rel=1e-6)  # ratio exactly 1.01


def test_downscale_depth_with_surface_ids():
    """With the renderer's surface ids, a steep smooth surface keeps its depth
    and only blocks that mix surfaces are zeroed."""
    depth = np.array([[2.0, 2.5, 1.0, 1.0], [2.0, 2.5, 1.0, 4.0]], dtype=np.float32)  # ratio 1.25: steep
    surface = np.array([[1, 1, 2, 2], [1, 1, 2, 3]], dtype=np.int64)
    half = writer.downscale_depth(depth, surface_id=surface)
    assert half[0, 0] == pytest.approx(2.25)  # one surface, kept despite ratio 1.25
    assert half[0, 1] == 0.0  # surfaces 2 and 3 meet
    assert writer.downscale_depth(depth)[0, 0] == 0.0  # the ratio rule alone rejects it


def test_downscale_rgb_is_area_and_mask_is_any():
    rgb = np.zeros((4, 4, 4), np.uint8)
    rgb[0, 0] = [200, 100, 40, 255]
    rgb[..., 3] = 255
    half = writer.downscale_rgb(rgb)
    assert (
        half.shape == (2, 2, 4) and half[0, 0].tolist() == [50, 25, 10, 255] and half[1, 1].tolist() == [0, 0, 0, 255]
    )
    mask = np.zeros((4, 4), bool)
    mask[3, 0] = True
    assert writer.downscale_mask(mask).tolist() == [[False, False], [True, False]]


def test_background_writer_reraises(tmp_path):
    def fail():
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        with writer.BackgroundWriter() as out:
            out.submit(fail)
    with writer.BackgroundWriter() as out:
        out.submit(writer.write_json, tmp_path / "a.json", {"b": 1, "a": [1.5]})
    assert (tmp_path / "a.json").read_text() == '{\n  "a": [\n    1.5\n  ],\n  "b": 1\n}\n'
