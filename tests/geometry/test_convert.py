"""Each converter pinned to a known value of its foreign convention."""

import math

import numpy as np
import pycolmap
import torch

from pastel_core.geometry import convert, se3

F64 = torch.float64


def test_nerfies_first_dycheck_camera():
    """DyCheck's 0_00000: Record3D's first camera in OpenGL axes, so the
    OpenCV orientation is diag(1, -1, -1) and the position the origin."""
    cam_from_world = convert.cam_from_world_from_nerfies(
        torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=F64)), torch.zeros(3, dtype=F64))
    assert torch.equal(cam_from_world, torch.diag(torch.tensor([1.0, -1.0, -1.0, 1.0], dtype=F64)))


def test_nerfies_position_is_the_centre_and_orientation_world_to_camera():
    rot = se3.axis_angle_to_rotmat(torch.tensor([0.2, -0.4, 0.1], dtype=F64))
    position = torch.tensor([0.5, -1.0, 2.0], dtype=F64)
    cam_from_world = convert.cam_from_world_from_nerfies(rot, position)
    assert torch.allclose(se3.camera_centers(cam_from_world), position, atol=1e-12)
    ahead = position + 3.0 * rot[2]  # optical axis = orientation's third row
    assert torch.allclose(se3.transform_points(cam_from_world, ahead[None])[0],
                          torch.tensor([0.0, 0.0, 3.0], dtype=F64), atol=1e-12)


def test_nerfies_intrinsics_shift_to_pixel_centres():
    K = convert.intrinsics_from_nerfies(719.9, (358.9, 484.9), pixel_aspect_ratio=1.0)
    assert torch.allclose(K, torch.tensor([[719.9, 0, 358.4], [0, 719.9, 484.4], [0, 0, 1]], dtype=F64))


def test_opengl_identity_looks_down_minus_z():
    cam_from_world = convert.cam_from_world_from_opengl(torch.eye(4, dtype=F64))
    p = se3.transform_points(cam_from_world, torch.tensor([[0.0, 1.0, -5.0]], dtype=F64))[0]
    assert torch.allclose(p, torch.tensor([0.0, -1.0, 5.0], dtype=F64))  # ahead, above = image up


def test_nerf_transforms_intrinsics_from_angle():
    K = convert.intrinsics_from_nerf_transforms(800, 800, camera_angle_x=2 * math.atan(0.5))
    assert torch.allclose(K, torch.tensor([[800.0, 0, 399.5], [0, 800.0, 399.5], [0, 0, 1]], dtype=F64))


def test_colmap_matches_pycolmap():
    quat_wxyz = torch.tensor([0.9, 0.1, -0.3, 0.2], dtype=F64)
    quat_wxyz = quat_wxyz / quat_wxyz.norm()
    tvec = torch.tensor([0.3, -0.2, 1.5], dtype=F64)
    rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(quat_wxyz[[1, 2, 3, 0]].numpy()), tvec.numpy())
    ours = convert.cam_from_world_from_colmap(quat_wxyz, tvec)
    assert np.allclose(ours[:3].numpy(), rigid.matrix(), atol=1e-12)


def test_colmap_intrinsics_pixel_centres():
    K = convert.intrinsics_from_colmap(500.0, 500.0, 320.0, 240.0)
    assert K[0, 2] == 319.5 and K[1, 2] == 239.5


def test_kubric_blender_camera_tilted_up_90_degrees():
    """Blender rotation_euler (90 deg, 0, 0): the camera looks along world +y
    with +z up; OpenCV axes right (1,0,0), down (0,0,-1), forward (0,1,0)."""
    quat = torch.tensor([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0], dtype=F64)
    position = torch.tensor([0.0, -15.0, 1.0], dtype=F64)
    cam_from_world = convert.cam_from_world_from_kubric(quat, position)
    expected_rot = torch.tensor([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=F64)
    assert torch.allclose(cam_from_world[:3, :3], expected_rot, atol=1e-12)
    assert torch.allclose(se3.camera_centers(cam_from_world), position, atol=1e-12)


def test_kubric_normalised_intrinsics():
    k_norm = torch.tensor([[1.4222, 0, -0.5], [0, -2.1333, -0.5], [0, 0, -1]], dtype=F64)
    K = convert.intrinsics_from_kubric(k_norm, 576, 384)
    assert torch.allclose(K[0], torch.tensor([1.4222 * 576, 0, 287.5], dtype=F64))
    assert torch.allclose(K[1], torch.tensor([0, 2.1333 * 384, 191.5], dtype=F64))
