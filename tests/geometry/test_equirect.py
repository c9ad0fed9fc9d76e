import math

import pytest
import torch

from pastel_core.geometry import equirect

F64 = torch.float64


@pytest.mark.parametrize(
    ("direction", "uv"),
    [
        ((1.0, 0.0, 0.0), (1024.0, 512.0)),  # theta = 0: the panorama centre
        ((0.0, 1.0, 0.0), (1536.0, 512.0)),  # theta = +90 deg: right half
        ((0.0, -1.0, 0.0), (512.0, 512.0)),
        ((0.0, 0.0, 1.0), (1024.0, 0.0)),  # up: top row
        ((1.0, 0.0, -1.0), (1024.0, 768.0)),  # 45 deg down
    ],
)
def test_points_on_a_sphere_land_on_known_pixels(direction, uv):
    centre = torch.tensor([0.3, -2.0, 1.5], dtype=F64)
    d = torch.tensor(direction, dtype=F64)
    point_in_pano = 3.7 * d / d.norm()  # the panorama frame has its origin at the centre
    theta, phi, dist = equirect.angles_from_points(point_in_pano + centre - centre)
    u, v = equirect.uv_from_angles(theta, phi, 2048, 1024)
    assert (float(u), float(v)) == pytest.approx(uv, abs=1e-9)
    assert float(dist) == pytest.approx(3.7)


def test_inverse_round_trip_and_directions():
    gen = torch.Generator().manual_seed(0)
    u = torch.rand(100, generator=gen, dtype=F64) * 2048
    v = torch.rand(100, generator=gen, dtype=F64) * 2048
    theta, phi = equirect.angles_from_uv(u, v, 2048, 2048)
    u2, v2 = equirect.uv_from_angles(theta, phi, 2048, 2048)
    assert torch.allclose(u, u2) and torch.allclose(v, v2)
    dirs = equirect.directions_from_angles(theta, phi)
    t2, p2, r2 = equirect.angles_from_points(dirs)
    assert torch.allclose(t2, theta) and torch.allclose(p2, phi) and torch.allclose(r2, torch.ones_like(r2))


def test_pixel_index_wraps_u_and_clamps_v():
    idx = equirect.pixel_index(torch.tensor([0.2, 2048.0, -0.5]), torch.tensor([0.0, 2048.0, 10.7]), 2048, 2048)
    assert idx.tolist() == [0, 2047 * 2048 + 0, 10 * 2048 + 2047]


def test_solid_angles_sum_to_the_sphere():
    assert float(equirect.pixel_solid_angles(64, 32).sum()) == pytest.approx(4 * math.pi)
    centres = equirect.pixel_center_directions(64, 32)
    assert torch.allclose(centres.norm(dim=-1), torch.ones(32, 64, dtype=F64))
