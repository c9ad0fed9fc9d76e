import math

import torch

from pastel_core.geometry.se3 import camera_centers, look_at
from pastel_core.panorama.frame import pano_from_world
from pastel_core.trajectory.baselines import plan_linear, random_cartesian
from pastel_core.trajectory.config import SourceSchedule
from pastel_core.trajectory.plan import PanoramaGeometry

F64 = torch.float64
UP = torch.tensor([0.0, 1.0, 0.0], dtype=F64)
CENTRE = torch.tensor([0.0, 1.0, 0.0], dtype=F64)


def _setup():
    eyes = torch.stack([torch.tensor([x, 1.0, 4.0], dtype=F64) for x in (-0.5, 0.0, 0.5)])
    cams = look_at(eyes, CENTRE.expand(3, 3), UP.expand(3, 3))
    geo = PanoramaGeometry(CENTRE, pano_from_world(CENTRE, UP, torch.tensor([0.0, 0.0, -1.0], dtype=F64)), UP,
                           2048, 1024, math.radians(60), 3.0, [])
    return cams, geo


def test_linear_moves_straight_from_the_first_frame_with_fixed_orientation():
    cams, geo = _setup()
    plans = plan_linear(cams, geo, 4, 7, SourceSchedule.VIDEO)
    chord = 2 * float((camera_centers(cams[0]) - CENTRE).norm()) * math.sin(math.radians(30))
    for p in plans:
        centres = camera_centers(p.cam_from_world)
        assert torch.allclose(p.cam_from_world[:, :3, :3], cams[0, :3, :3].expand(7, 3, 3), atol=1e-12)
        assert torch.allclose(centres[0], camera_centers(cams[0]), atol=1e-12)
        steps = centres[1:] - centres[:-1]
        assert torch.allclose(steps, steps[0].expand_as(steps), atol=1e-12)  # a straight line at constant speed
        assert float((centres[-1] - centres[0]).norm()) == float(torch.tensor(chord)) or abs(
            float((centres[-1] - centres[0]).norm()) - chord) < 1e-9
    plus_u = next(p for p in plans if p.direction_uv[0] > 0.5)
    move = camera_centers(plus_u.cam_from_world[-1]) - camera_centers(cams[0])
    assert float(move @ cams[0, 0, :3]) < 0  # +u is the camera's left (-x)


def test_random_cartesian_is_seeded_and_looks_at_the_centre():
    cams, geo = _setup()
    a = random_cartesian(cams, geo, 5, 7, SourceSchedule.VIDEO, seed=3)
    b = random_cartesian(cams, geo, 5, 7, SourceSchedule.VIDEO, seed=3)
    c = random_cartesian(cams, geo, 5, 7, SourceSchedule.VIDEO, seed=4)
    assert all(torch.equal(x.cam_from_world, y.cam_from_world) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x.cam_from_world, y.cam_from_world) for x, y in zip(a, c, strict=True))
    for p in a:
        end = p.cam_from_world[-1]
        to_centre = CENTRE - camera_centers(end)
        assert float(end[2, :3] @ (to_centre / to_centre.norm())) > 1 - 1e-9
