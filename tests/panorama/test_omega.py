"""Omega_R: the per-frame margins against plain back-projection, the
relaxation steps on hand-made margins, and a wall that leaves the region empty."""

import math

import numpy as np
import pytest
import torch

from pastel_core.geometry.camera import backproject_depth
from pastel_core.geometry.se3 import se3_inverse, transform_points
from pastel_core.panorama.build import PanoramaInputs, build_panorama, spherical_centre
from pastel_core.panorama.omega import RELAXATION, OmegaReading, choose_radius, frame_margins
from tests.helpers.panorama import UP, panorama_inputs


def _reference_margins(inp: PanoramaInputs, centre: torch.Tensor, reading: OmegaReading, stride: int) -> np.ndarray:
    pts = backproject_depth(torch.from_numpy(inp.depth_m).double(), inp.intrinsics, se3_inverse(inp.cam_from_world))
    out = []
    for t in range(len(pts)):
        if reading is OmegaReading.DEPTH:
            z = torch.from_numpy(inp.depth_m[t]).double()
            centre_depth = float(transform_points(inp.cam_from_world[t], centre[None])[0, 2])
            out.append(float(z[z > 0].max()) - centre_depth)
        else:
            sub = pts[t][::stride, ::stride].reshape(-1, 3)
            sub = sub[~torch.isnan(sub[:, 0])]
            out.append(float((sub - centre).norm(dim=-1).max()))
    return np.array(out)


@pytest.mark.parametrize("reading", list(OmegaReading))
@pytest.mark.parametrize("chunk_frames", [1, 2, 10])
def test_margins_match_plain_back_projection(reading, chunk_frames):
    inp = panorama_inputs(num_frames=5)
    centre, _, _ = spherical_centre(inp, 0.3, 10_000, 1)
    got = frame_margins(inp.depth_m, inp.cam_from_world, inp.intrinsics, centre, reading, chunk_frames, 3)
    np.testing.assert_allclose(got, _reference_margins(inp, centre, reading, 3), rtol=1e-6, atol=1e-6)


def test_a_frame_without_valid_depth_has_no_margin():
    inp = panorama_inputs(num_frames=3)
    depth = inp.depth_m.copy()
    depth[1] = 0.0
    centre, _, _ = spherical_centre(inp, 0.3, 10_000, 1)
    for reading in OmegaReading:
        got = frame_margins(depth, inp.cam_from_world, inp.intrinsics, centre, reading, 2, 1)
        assert got[1] == -np.inf and np.isfinite(got[[0, 2]]).all()


def test_radius_is_relaxed_in_steps_until_enough_frames_qualify():
    margins = np.array([0.3, 0.2, -0.5])
    full = choose_radius(np.array([1.5, 1.01]), 1.0, 1, OmegaReading.DEPTH)
    assert (full.radius_m, full.frames, full.relaxed) == (1.0, 2, None)
    one = choose_radius(margins, 1.0, 1, OmegaReading.DEPTH)  # 0.3 >= R/4, not R/2
    assert one.radius_m == 0.25 and one.frames == 1 and "0 of 3 frames" in one.relaxed and "0.25 R" in one.relaxed
    two = choose_radius(margins, 1.0, 2, OmegaReading.DEPTH)  # 0.2 >= R/8
    assert two.radius_m == 0.125 and two.frames == 2
    three = choose_radius(margins, 1.0, 3, OmegaReading.DEPTH)  # the third frame lies wholly in front: no constraint
    assert three.radius_m is None and three.frames == 3 and "every valid point" in three.relaxed
    capped = choose_radius(np.array([0.6, -np.inf]), 1.0, 5, OmegaReading.DEPTH)  # one frame has depth at all
    assert capped.radius_m == 0.5 and capped.frames == 1
    at_the_radius = choose_radius(np.array([0.5, 0.5 + 1e-9]), 1.0, 1, OmegaReading.DEPTH)  # not clear of R/2
    assert at_the_radius.radius_m == 0.25
    assert RELAXATION[0] == 1.0 and RELAXATION[-1] == 0.0 and list(RELAXATION) == sorted(RELAXATION, reverse=True)


def _facing_a_wall(num_frames=4, h=12, w=16) -> PanoramaInputs:
    """Cameras side by side on the x axis looking down -z at a flat wall at z = -3 (every depth 3 m)."""
    cams = torch.eye(4, dtype=torch.float64).repeat(num_frames, 1, 1)
    cams[:, 0, 3] = -torch.linspace(-0.3, 0.3, num_frames, dtype=torch.float64)  # centres at x = -0.3..0.3
    cams[:, 1:3] *= -1  # y down, z forward: look down world -z
    K = torch.tensor([[14.0, 0, (w - 1) / 2], [0, 14.0, (h - 1) / 2], [0, 0, 1]], dtype=torch.float64)
    depth = np.full((num_frames, h, w), 3.0, np.float32)
    rgb = np.full((num_frames, h, w, 3), 128, np.uint8)
    return PanoramaInputs(depth, rgb, cams, K.expand(num_frames, 3, 3).contiguous(), UP)


def test_a_wall_within_r_of_the_centre_relaxes_r_and_every_frame_keeps_a_hull():
    inp = _facing_a_wall()
    out = build_panorama(inp, 64, 32, 0.3, math.radians(60), omega=OmegaReading.DEPTH)
    # Every point lies on the wall at depth 3, and so does P^c (z_t(P^c) = 3): no point lies behind it, even
    # at R = 0, so the constraint is dropped.
    assert out.search_radius_m > 0
    assert out.omega.radius_m is None and out.omega.frames == 4
    assert "even at R = 0" in out.omega.relaxed
    sizes = np.diff(out.hull_offsets)
    assert (sizes > 0).all()
    # The distance reading needs no relaxation: half the points lie beyond the median distance > R.
    by_distance = build_panorama(inp, 64, 32, 0.3, math.radians(60), omega=OmegaReading.DISTANCE)
    assert by_distance.omega.radius_m == by_distance.search_radius_m and by_distance.omega.relaxed is None
    assert (np.diff(by_distance.hull_offsets) > 0).all()
