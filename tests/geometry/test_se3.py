import math

import pycolmap
import pytest
import torch

from pastel_core.errors import ConventionError, ShapeError
from pastel_core.geometry import se3

F64 = torch.float64


def _random_rigid(n: int, gen: torch.Generator) -> torch.Tensor:
    rot = se3.quat_to_rotmat(torch.randn(n, 4, generator=gen, dtype=F64))
    return se3.make_transform(rot, torch.randn(n, 3, generator=gen, dtype=F64))


def test_quaternion_gives_rotation_and_round_trips():
    gen = torch.Generator().manual_seed(0)
    quat = torch.randn(500, 4, generator=gen, dtype=F64)
    rot = se3.quat_to_rotmat(quat)
    se3.check_rotation(rot, atol=1e-12)
    back = se3.rotmat_to_quat(rot)
    unit = quat / quat.norm(dim=-1, keepdim=True)
    unit = torch.where(unit[:, :1] < 0, -unit, unit)
    assert torch.allclose(back, unit, atol=1e-12)
    assert (back[:, 0] >= 0).all()


def test_rotmat_to_quat_handles_half_turns():
    for axis in torch.eye(3, dtype=F64):
        rot = se3.axis_angle_to_rotmat(axis * math.pi)
        assert torch.allclose(se3.quat_to_rotmat(se3.rotmat_to_quat(rot)), rot, atol=1e-12)


def test_quaternion_matches_pycolmap():
    """Independent reference: pycolmap's Rotation3d takes xyzw."""
    gen = torch.Generator().manual_seed(1)
    for quat in torch.randn(20, 4, generator=gen, dtype=F64):
        quat = quat / quat.norm()
        ref = pycolmap.Rotation3d(quat[[1, 2, 3, 0]].numpy()).matrix()
        assert torch.allclose(se3.quat_to_rotmat(quat), torch.from_numpy(ref), atol=1e-12)


def test_pinned_quaternion_90deg_about_z():
    quat = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], dtype=F64)
    expected = torch.tensor([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=F64)
    assert torch.allclose(se3.quat_to_rotmat(quat), expected, atol=1e-12)


def test_axis_angle_matches_quaternion_and_is_smooth_at_zero():
    gen = torch.Generator().manual_seed(2)
    v = torch.randn(50, 3, generator=gen, dtype=F64)
    angle = v.norm(dim=-1, keepdim=True)
    quat = torch.cat([torch.cos(angle / 2), torch.sin(angle / 2) * v / angle], -1)
    assert torch.allclose(se3.axis_angle_to_rotmat(v), se3.quat_to_rotmat(quat), atol=1e-12)
    assert torch.allclose(se3.axis_angle_to_rotmat(torch.zeros(3, dtype=F64)), torch.eye(3, dtype=F64))


def test_se3_inverse_round_trip():
    gen = torch.Generator().manual_seed(3)
    b_from_a = _random_rigid(10, gen)
    eye = torch.eye(4, dtype=F64).expand(10, 4, 4)
    assert torch.allclose(b_from_a @ se3.se3_inverse(b_from_a), eye, atol=1e-12)
    assert torch.allclose(se3.se3_inverse(b_from_a), torch.linalg.inv(b_from_a), atol=1e-12)


def test_sim3_inverse_and_scale():
    gen = torch.Generator().manual_seed(4)
    rigid = _random_rigid(5, gen)
    sim = rigid.clone()
    sim[:, :3, :3] *= 2.5
    assert torch.allclose(se3.sim3_scale(sim), torch.full((5,), 2.5, dtype=F64))
    assert torch.allclose(se3.sim3_inverse(sim) @ sim, torch.eye(4, dtype=F64).expand(5, 4, 4), atol=1e-12)


def test_transform_points_matches_homogeneous_product():
    gen = torch.Generator().manual_seed(5)
    b_from_a = _random_rigid(1, gen)[0]
    pts = torch.randn(7, 3, generator=gen, dtype=F64)
    homog = torch.cat([pts, torch.ones(7, 1, dtype=F64)], -1)
    assert torch.allclose(se3.transform_points(b_from_a, pts), (homog @ b_from_a.T)[:, :3], atol=1e-12)


def test_retarget_keeps_every_projection():
    """A Sim(3) change of world frame must not change what any camera sees."""
    gen = torch.Generator().manual_seed(6)
    cam_from_world = _random_rigid(4, gen)
    new_from_world = _random_rigid(1, gen)[0]
    new_from_world[:3, :3] *= 0.37
    pts_world = torch.randn(9, 3, generator=gen, dtype=F64)
    cam_from_new = se3.retarget_cam_from_world(cam_from_world, new_from_world)
    se3.check_rotation(cam_from_new[:, :3, :3], atol=1e-12)
    pts_new = se3.transform_points(new_from_world, pts_world)
    for i in range(4):
        a = se3.transform_points(cam_from_world[i], pts_world)
        b = se3.transform_points(cam_from_new[i], pts_new)
        assert torch.allclose(a[:, :2] / a[:, 2:], b[:, :2] / b[:, 2:], atol=1e-10)
        assert torch.allclose(b[:, 2], 0.37 * a[:, 2], atol=1e-10)  # depth scales


def test_look_at_points_the_optical_axis_at_the_target():
    eye = torch.tensor([1.0, 2.0, 3.0], dtype=F64)
    target = torch.tensor([-0.5, 0.3, 0.0], dtype=F64)
    up = torch.tensor([0.0, 1.0, 0.0], dtype=F64)
    cam_from_world = se3.look_at(eye, target, up)
    se3.check_rotation(cam_from_world[:3, :3], atol=1e-12)
    target_in_cam = se3.transform_points(cam_from_world, target[None])[0]
    assert torch.allclose(target_in_cam[:2], torch.zeros(2, dtype=F64), atol=1e-12)
    assert target_in_cam[2] > 0
    assert torch.allclose(se3.camera_centers(cam_from_world), eye, atol=1e-12)
    image_up_in_world = -cam_from_world[1, :3]  # camera -y
    assert image_up_in_world @ up > 0  # upright, not upside down
    assert abs(float(torch.linalg.det(torch.stack([image_up_in_world, up, cam_from_world[2, :3]])))) < 1e-12
    assert abs(float(cam_from_world[0, :3] @ up)) < 1e-12  # no roll


def test_look_at_rejects_degenerate_input():
    z = torch.zeros(3, dtype=F64)
    with pytest.raises(ConventionError):
        se3.look_at(z, z, torch.tensor([0, 1.0, 0], dtype=F64))
    with pytest.raises(ConventionError):
        se3.look_at(z, torch.tensor([0, 1.0, 0], dtype=F64), torch.tensor([0, 1.0, 0], dtype=F64))


def test_check_rotation_rejects_reflections_and_shapes():
    with pytest.raises(ConventionError):
        se3.check_rotation(torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=F64)))
    with pytest.raises(ShapeError):
        se3.check_rotation(torch.eye(4, dtype=F64))
    with pytest.raises(ConventionError):
        se3.quat_to_rotmat(torch.zeros(4, dtype=F64))
