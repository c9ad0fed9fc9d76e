import math

import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.geometry.se3 import (
    camera_centers,
    check_rotation,
    interpolate_cam_from_world,
    look_at,
    quat_slerp,
    quat_to_rotmat,
    rotmat_to_quat,
    transform_points,
)
from pastel_core.panorama.frame import pano_from_world
from pastel_core.trajectory.config import SourceSchedule
from pastel_core.trajectory.plan import (
    PanoramaGeometry,
    directions,
    novel_camera,
    plan_panorama,
    source_schedule,
    start_frame,
)

F64 = torch.float64
UP = torch.tensor([0.0, 1.0, 0.0], dtype=F64)
CENTRE = torch.tensor([0.0, 1.0, 0.0], dtype=F64)


def _geometry(hulls, alpha_deg=40.0, W=2048, H=1024):
    pano_T = pano_from_world(CENTRE, UP, torch.tensor([0.0, 0.0, -1.0], dtype=F64))
    return PanoramaGeometry(CENTRE, pano_T, UP, W, H, math.radians(alpha_deg), 3.0, hulls)


def _cameras(n=5):
    eyes = torch.stack([torch.tensor([x, 1.0, 4.0], dtype=F64) for x in torch.linspace(-0.5, 0.5, n).tolist()])
    return look_at(eyes, CENTRE.expand(n, 3), UP.expand(n, 3))


def test_directions_are_evenly_spaced_unit_vectors():
    d = directions(4)
    assert torch.allclose(d, torch.tensor([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]], dtype=F64), atol=1e-12)
    assert torch.allclose(directions(8).norm(dim=-1), torch.ones(8, dtype=F64))


def test_start_camera_is_the_frame_reaching_furthest():
    W, H = 100, 50
    hulls = [
        np.array([[40, 20], [60, 20], [60, 30], [40, 30]], np.int32),  # central
        np.array([[70, 22], [90, 22], [80, 28]], np.int32),  # furthest right (+u)
        np.array([[45, 35], [55, 35], [50, 48]], np.int32),  # furthest down (+v)
        np.zeros((0, 2), np.int32),  # no point in Omega_R: never chosen
    ]
    assert start_frame(hulls, torch.tensor([1.0, 0.0], dtype=F64), W, H) == 1
    assert start_frame(hulls, torch.tensor([0.0, 1.0], dtype=F64), W, H) == 2
    assert start_frame(hulls, torch.tensor([-1.0, 0.0], dtype=F64), W, H) == 0
    assert start_frame(hulls, torch.tensor([0.0, -1.0], dtype=F64), W, H) == 0
    with pytest.raises(StageError, match="Omega_R"):
        start_frame([np.zeros((0, 2), np.int32)], torch.tensor([1.0, 0.0], dtype=F64), W, H)


@pytest.mark.parametrize("m", range(8))
def test_novel_camera_looks_at_the_centre_from_the_same_distance(m):
    cams = _cameras()
    geo = _geometry([])
    d = directions(8)[m]
    novel = novel_camera(cams[2], geo, d)
    check_rotation(novel[:3, :3], atol=1e-12)
    centre_in_cam = transform_points(novel, CENTRE[None])[0]
    assert torch.allclose(centre_in_cam[:2], torch.zeros(2, dtype=F64), atol=1e-9) and centre_in_cam[2] > 0
    radius = float((camera_centers(cams[2]) - CENTRE).norm())
    assert float((camera_centers(novel) - CENTRE).norm()) == pytest.approx(radius)
    # The view moved by the angular step alpha along d_m (horizontal and vertical directions: the
    # great-circle angle, since the start view is on the equator).
    before, after = cams[2][2, :3], novel[2, :3]
    if abs(float(d[1])) < 1e-9 or abs(float(d[0])) < 1e-9:
        assert math.degrees(math.acos(float(before @ after))) == pytest.approx(40.0, abs=1e-6)


def test_vertical_steps_are_alpha_on_a_square_panorama_too():
    cams = _cameras()
    novel = novel_camera(cams[2], _geometry([], W=2048, H=2048), torch.tensor([0.0, 1.0], dtype=F64))
    assert math.degrees(math.acos(float(cams[2][2, :3] @ novel[2, :3]))) == pytest.approx(40.0, abs=1e-6)


def test_novel_camera_moves_the_view_towards_plus_u_and_down():
    """+u is counter-clockwise about up (the viewer's left); +v is down."""
    cams = _cameras()
    geo = _geometry([])
    left = novel_camera(cams[2], geo, torch.tensor([1.0, 0.0], dtype=F64))
    down = novel_camera(cams[2], geo, torch.tensor([0.0, 1.0], dtype=F64))
    x_cam0 = cams[2][0, :3]  # image right in world
    assert float(left[2, :3] @ x_cam0) < -0.5  # looks to the start camera's left
    assert float(down[2, :3] @ UP) < -0.5  # looks down


def test_slerp_endpoints_and_orthonormal_path():
    gen = torch.Generator().manual_seed(0)
    q0, q1 = torch.randn(4, generator=gen, dtype=F64), torch.randn(4, generator=gen, dtype=F64)
    t = torch.linspace(0, 1, 11, dtype=F64)
    path = quat_slerp(q0, q1, t)
    r = quat_to_rotmat(path)
    check_rotation(r, atol=1e-12)
    assert torch.allclose(r[0], quat_to_rotmat(q0), atol=1e-12)
    assert torch.allclose(r[-1], quat_to_rotmat(q1), atol=1e-12)
    # constant angular speed: the angle between successive rotations is equal
    rel = r[1:] @ r[:-1].transpose(1, 2)
    angles = torch.arccos(((rel.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1))
    assert torch.allclose(angles, angles[0].expand_as(angles), atol=1e-9)
    near = quat_slerp(q0, q0 + 1e-12, t)  # degenerate arc
    assert torch.allclose(quat_to_rotmat(near), quat_to_rotmat(q0).expand(11, 3, 3), atol=1e-9)


def test_pose_interpolation_endpoints_and_centres():
    cams = _cameras()
    t = torch.linspace(0, 1, 5, dtype=F64)
    path = interpolate_cam_from_world(cams[0], cams[4], t)
    assert torch.allclose(path[0], cams[0], atol=1e-12) and torch.allclose(path[-1], cams[4], atol=1e-12)
    centres = camera_centers(path)
    assert torch.allclose(centres[2], (camera_centers(cams[0]) + camera_centers(cams[4])) / 2, atol=1e-12)
    check_rotation(path[:, :3, :3], atol=1e-12)
    assert torch.allclose(rotmat_to_quat(path[0, :3, :3]), rotmat_to_quat(cams[0, :3, :3]), atol=1e-12)


def test_source_schedules():
    video = source_schedule(10, 49, SourceSchedule.VIDEO, 3)
    assert video[0] == 0 and video[-1] == 9 and list(video) == sorted(video) and len(video) == 49
    assert source_schedule(10, 49, SourceSchedule.START, 3) == (3,) * 49
    for start in (0, 3, 9):
        played = source_schedule(10, 49, SourceSchedule.FROM_START, start)
        assert played[0] == start and len(played) == 49 and all(0 <= t <= 9 for t in played)
        steps = np.abs(np.diff(played))
        assert steps.max() <= 1  # 49 steps over 9 frame steps: never a jump, at the last frame it turns back
        turn = next((i for i in range(48) if played[i + 1] < played[i]), None)
        if turn is not None:
            assert played[turn] == 9 and list(played[:turn + 1]) == sorted(played[:turn + 1])
    assert source_schedule(10, 49, SourceSchedule.FROM_START, 0) == video  # from frame 0 it is the video
    assert source_schedule(1, 5, SourceSchedule.FROM_START, 0) == (0,) * 5


def test_from_start_trajectories_begin_at_the_chosen_camera():
    """Eq. 7 read from c_m's own pose: step 0 is c_m's camera, the video plays from c_m's time."""
    cams = _cameras()
    hulls = [np.array([[1000 + 40 * t, 500], [1010 + 40 * t, 520], [990 + 40 * t, 530]], np.int32) for t in range(5)]
    geo = _geometry(hulls)
    video = plan_panorama(cams, geo, 4, 9, SourceSchedule.VIDEO)
    from_start = plan_panorama(cams, geo, 4, 9, SourceSchedule.FROM_START)
    for v, p in zip(video, from_start, strict=True):
        assert p.start_frame == v.start_frame and p.source_frames[0] == p.start_frame
        assert torch.allclose(p.cam_from_world[0], cams[p.start_frame], atol=1e-12)
        assert torch.allclose(p.cam_from_world[-1], v.cam_from_world[-1], atol=1e-12)  # the same novel camera
        # Every step lies on the path from c_m's camera to the novel camera: its centre on the segment.
        c0, c1 = camera_centers(p.cam_from_world[0]), camera_centers(p.cam_from_world[-1])
        for k, centre in enumerate(camera_centers(p.cam_from_world)):
            assert torch.allclose(centre, c0 + (c1 - c0) * k / 8, atol=1e-9)


def test_plan_starts_at_input_cameras_and_ends_at_the_novel_camera():
    cams = _cameras()
    hulls = [np.array([[1000 + 40 * t, 500], [1010 + 40 * t, 520], [990 + 40 * t, 530]], np.int32) for t in range(5)]
    geo = _geometry(hulls)
    plans = plan_panorama(cams, geo, 4, 9, SourceSchedule.VIDEO)
    assert len(plans) == 4
    for p in plans:
        assert p.cam_from_world.shape == (9, 4, 4)
        assert torch.allclose(p.cam_from_world[0], cams[p.source_frames[0]], atol=1e-12)  # step 0 = frame 0's camera
        target = novel_camera(cams[p.start_frame], geo, torch.tensor(p.direction_uv, dtype=F64))
        assert torch.allclose(p.cam_from_world[-1], target, atol=1e-12)
    d_plus_u = next(p for p in plans if p.direction_uv[0] > 0.5)
    assert d_plus_u.start_frame == 4  # the hull furthest along +u


def test_without_alignment_every_step_is_the_target():
    """Table 4 'w/o trajectory alignment': theta_l = 1, an abrupt jump to the novel camera."""
    cams = _cameras()
    hulls = [np.array([[1000 + 40 * t, 500], [1010 + 40 * t, 520], [990 + 40 * t, 530]], np.int32) for t in range(5)]
    geo = _geometry(hulls)
    aligned = plan_panorama(cams, geo, 4, 9, SourceSchedule.VIDEO)
    jumped = plan_panorama(cams, geo, 4, 9, SourceSchedule.VIDEO, align=False)
    for a, j in zip(aligned, jumped, strict=True):
        assert a.start_frame == j.start_frame
        assert torch.allclose(j.cam_from_world, a.cam_from_world[-1].expand(9, 4, 4), atol=1e-12)
