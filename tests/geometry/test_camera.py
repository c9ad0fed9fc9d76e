import cv2
import numpy as np
import pytest
import torch

from pastel_core.geometry import camera, se3

F64 = torch.float64


def test_scale_intrinsics_pinned_value():
    K = camera.intrinsics_matrix(720.0, 720.0, 359.5, 479.5)
    K2 = camera.scale_intrinsics(K, 2.0)
    assert K2.tolist() == [[360.0, 0.0, 179.5], [0.0, 360.0, 239.5], [0.0, 0.0, 1.0]]
    assert camera.scaled_image_size(720, 960, 2) == (360, 480)


def test_scale_intrinsics_agrees_with_area_downscaling():
    """The ray through a 2x pixel centre hits, at 1x, the centre of the 2x2
    block that INTER_AREA averages into that pixel; checked on a ramp image,
    whose block average equals its value at the block centre."""
    K1 = camera.intrinsics_matrix(50.0, 50.0, 31.5, 23.5)
    K2 = camera.scale_intrinsics(K1, 2.0)
    uv2 = camera.pixel_grid(24, 32, dtype=F64).reshape(-1, 2)
    rays = camera.unproject(uv2, torch.ones(len(uv2), dtype=F64), K2)
    uv1, _ = camera.project(rays, K1)
    assert torch.allclose(uv1, 2.0 * uv2 + 0.5, atol=1e-9)
    u, v = np.meshgrid(np.arange(64, dtype=np.float64), np.arange(48, dtype=np.float64))
    ramp = (0.01 * u + 0.02 * v + 0.1).astype(np.float32)
    small = cv2.resize(ramp, (32, 24), interpolation=cv2.INTER_AREA).reshape(-1)
    expected = 0.01 * uv1[:, 0] + 0.02 * uv1[:, 1] + 0.1
    assert np.allclose(small, expected.numpy(), atol=1e-5)


def test_project_unproject_round_trip_and_behind_camera():
    gen = torch.Generator().manual_seed(0)
    K = camera.intrinsics_matrix(100.0, 110.0, 40.0, 30.0, skew=0.5)
    pts = torch.randn(100, 3, generator=gen, dtype=F64)
    pts[:, 2] = pts[:, 2].abs() + 0.5
    uv, z = camera.project(pts, K)
    assert torch.allclose(camera.unproject(uv, z, K), pts, atol=1e-10)
    uv_behind, _ = camera.project(torch.tensor([[0.0, 0.0, -1.0]], dtype=F64), K)
    assert torch.isnan(uv_behind).all()


def test_backproject_principal_point_and_invalid_depth():
    K = camera.intrinsics_matrix(10.0, 10.0, 2.0, 1.0)
    depth = torch.full((3, 5), 2.0, dtype=F64)
    depth[0, 0] = 0.0
    world_from_cam = se3.make_transform(torch.eye(3, dtype=F64), torch.tensor([1.0, 0.0, 0.0], dtype=F64))
    pts = camera.backproject_depth(depth, K, world_from_cam)
    assert torch.allclose(pts[1, 2], torch.tensor([1.0, 0.0, 2.0], dtype=F64))  # (u, v) = (cx, cy)
    assert torch.allclose(pts[1, 3], torch.tensor([1.2, 0.0, 2.0], dtype=F64))  # one pixel right
    assert torch.isnan(pts[0, 0]).all()


def test_backproject_then_project_lands_on_pixel_centres_batched():
    gen = torch.Generator().manual_seed(1)
    K = torch.stack([camera.intrinsics_matrix(30.0, 30.0, 7.5, 5.5), camera.intrinsics_matrix(25.0, 26.0, 7.0, 6.0)])
    cam_from_world = se3.look_at(torch.randn(2, 3, generator=gen, dtype=F64) * 3, torch.zeros(2, 3, dtype=F64),
                                 torch.tensor([0.0, 1.0, 0.0], dtype=F64))
    depth = torch.rand(2, 12, 16, generator=gen, dtype=F64) + 1.0
    pts = camera.backproject_depth(depth, K, se3.se3_inverse(cam_from_world))
    for i in range(2):
        pts_cam = se3.transform_points(cam_from_world[i], pts[i].reshape(-1, 3))
        uv, z = camera.project(pts_cam, K[i])
        assert torch.allclose(uv, camera.pixel_grid(12, 16, dtype=F64).reshape(-1, 2), atol=1e-9)
        assert torch.allclose(z, depth[i].reshape(-1), atol=1e-12)


def test_backproject_rejects_negative_depth():
    with pytest.raises(ValueError):
        camera.backproject_depth(-torch.ones(2, 2, dtype=F64), torch.eye(3, dtype=F64), torch.eye(4, dtype=F64))


def test_z_depth_from_ray_length():
    K = camera.intrinsics_matrix(10.0, 10.0, 1.0, 1.0)
    ray_length = torch.full((3, 3), 5.0, dtype=F64)
    z = camera.z_depth_from_ray_length(ray_length, K)
    assert z[1, 1] == 5.0  # principal point: ray = optical axis
    assert torch.isclose(z[0, 0], torch.tensor(5.0 / np.sqrt(1 + 0.01 + 0.01), dtype=F64))
