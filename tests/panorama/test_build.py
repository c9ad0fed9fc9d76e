"""The streaming panorama build against a plain, slow reference written from
the paper's equations, plus hand-made cases with known answers."""

import math

import cv2
import numpy as np
import pytest
import torch

from pastel_core.geometry.camera import backproject_depth
from pastel_core.geometry.equirect import angles_from_points, uv_from_angles
from pastel_core.geometry.se3 import se3_inverse, transform_points
from pastel_core.panorama.build import PanoramaInputs, build_panorama, spherical_centre
from pastel_core.panorama.omega import OmegaReading
from tests.helpers.panorama import F64, UP, panorama_inputs


def _world_points(inp: PanoramaInputs):
    pts = backproject_depth(torch.from_numpy(inp.depth_m).double(), inp.intrinsics, se3_inverse(inp.cam_from_world))
    return pts.reshape(len(pts), -1, 3)  # [T, N, 3], NaN where invalid


@pytest.mark.parametrize("quantised", [False, True])
def test_centre_matches_a_per_frame_sort_reference(quantised):
    inp = panorama_inputs()
    if quantised:  # many ties at the percentile
        inp = PanoramaInputs(np.round(inp.depth_m), inp.rgb, inp.cam_from_world, inp.intrinsics, UP)
    pts, depth = _world_points(inp), torch.from_numpy(inp.depth_m).reshape(len(inp.depth_m), -1).double()
    kept = []
    for t in range(len(pts)):
        valid = depth[t] > 0
        z, p = depth[t][valid], pts[t][valid]
        k = int(0.3 * len(z))
        order = torch.sort(z, stable=True).indices  # ties: lowest pixel index is "nearer"
        kept.append(p[order[k:]])
    expected = torch.cat(kept).mean(0)
    for chunk in (10_000, 200, 1):  # streaming must not change the result
        centre, median, _ = spherical_centre(inp, 0.3, chunk, 1)
        assert torch.allclose(centre, expected, atol=1e-4)
    all_pts = torch.cat([pts[t][depth[t] > 0] for t in range(len(pts))])
    assert median == pytest.approx(float((all_pts - centre).norm(dim=-1).median()), rel=1e-6)


def test_centre_ignores_the_near_30_percent():
    """Foreground at depth 1 on exactly 30% of each frame, background at 5:
    P^c is the background's mean."""
    inp = panorama_inputs(num_frames=3)
    depth = np.full_like(inp.depth_m, 5.0)
    n = depth[0].size
    depth.reshape(3, -1)[:, : int(0.3 * n)] = 1.0
    inp = PanoramaInputs(depth, inp.rgb, inp.cam_from_world, inp.intrinsics, UP)
    centre, _, _ = spherical_centre(inp, 0.3, 10_000, 1)
    pts = _world_points(inp)
    far = torch.cat([pts[t][torch.from_numpy(depth[t]).reshape(-1) > 2] for t in range(3)])
    assert torch.allclose(centre, far.mean(0), atol=1e-5)


@pytest.mark.parametrize("omega", list(OmegaReading))
@pytest.mark.parametrize("chunk_points", [300, 400, 10_000])  # 1 frame per chunk; 2, 2, 1 frames; all at once
def test_build_matches_a_plain_reference(chunk_points, omega):
    inp = panorama_inputs()
    W = H = 64
    alpha = math.radians(60)
    out = build_panorama(inp, W, H, 0.3, alpha, chunk_points=chunk_points, omega=omega)
    assert out.omega.radius_m == out.search_radius_m and out.omega.relaxed is None  # nothing to relax here
    # Reference: every point, in plain loops.
    centre = out.centre_in_world
    pts = _world_points(inp)
    dist_ref = np.zeros((H, W), np.float64)
    rgb_ref = np.zeros((H, W, 3), np.uint8)
    frames_ref = [set() for _ in range(H * W)]
    hulls_ref = []
    for t in range(len(pts)):
        valid = ~torch.isnan(pts[t][:, 0])
        p_pano = transform_points(out.pano_from_world, pts[t][valid])
        theta, phi, dist = angles_from_points(p_pano)
        u, v = uv_from_angles(theta, phi, W, H)
        col = torch.floor(u).long().clamp(max=W - 1)
        row = torch.floor(v).long().clamp(0, H - 1)
        colours = inp.rgb[t].reshape(-1, 3)[valid.numpy()]
        for j in range(len(col)):
            r, c, d = int(row[j]), int(col[j]), float(dist[j])
            frames_ref[r * W + c].add(t)
            if dist_ref[r, c] == 0 or d < dist_ref[r, c]:
                dist_ref[r, c], rgb_ref[r, c] = d, colours[j]
        centre_depth = float(transform_points(inp.cam_from_world[t], centre[None])[0, 2])
        z = torch.from_numpy(inp.depth_m[t]).reshape(-1)[valid]
        if omega is OmegaReading.DEPTH:
            inside = z >= max(0.0, centre_depth + out.search_radius_m)  # Omega_R: R beyond P^c's depth
        else:
            inside = dist >= out.search_radius_m  # Omega_R: R from P^c
        omega_points = inside
        cand = torch.stack([col[omega_points], row[omega_points]], -1).numpy().astype(np.int32)
        hulls_ref.append(cv2.convexHull(cand).reshape(-1, 2) if len(cand) else cand)
    np.testing.assert_allclose(out.distance_m, dist_ref, rtol=1e-6)  # float32 against float64
    np.testing.assert_array_equal(out.rgb, rgb_ref)
    np.testing.assert_array_equal(out.frame_count, np.array([len(s) for s in frames_ref]).reshape(H, W))
    for t, ref in enumerate(hulls_ref):
        got = out.hull_uv[out.hull_offsets[t]:out.hull_offsets[t + 1]]
        assert {tuple(x) for x in got} == {tuple(x) for x in ref}
    assert out.num_points == int((inp.depth_m > 0).sum())
    assert out.search_radius_m == pytest.approx(out.median_distance_m * math.tan(alpha / 2))


def test_panorama_frame_is_centred_on_the_view_and_up_is_vertical():
    inp = panorama_inputs()
    out = build_panorama(inp, 32, 32, 0.3, math.radians(30))
    rot = out.pano_from_world[:3, :3]
    assert torch.allclose(rot @ rot.T, torch.eye(3, dtype=F64), atol=1e-12)
    assert torch.allclose(rot[2], UP)  # +z_pano = world up
    mean_forward = inp.cam_from_world[:, 2, :3].mean(0)
    assert float(rot[0] @ mean_forward) > 0.9 and abs(float(rot[1] @ mean_forward)) < 1e-9  # theta = 0 ahead
    assert torch.allclose(transform_points(out.pano_from_world, out.centre_in_world[None])[0],
                          torch.zeros(3, dtype=F64), atol=1e-12)


def test_estimated_up_when_the_dataset_has_none():
    out = build_panorama(panorama_inputs(world_up=None), 32, 32, 0.3, math.radians(30))
    assert float(out.world_up @ UP) > 0.99


def test_the_chunk_size_does_not_change_the_panorama_by_a_bit():
    """``panorama.chunk_points`` only bounds memory: it is out of the stage's cache key."""
    inp = panorama_inputs(num_frames=6)
    outs = [build_panorama(inp, 64, 32, 0.3, math.radians(60), chunk_points=c) for c in (200, 700, 100_000)]
    for other in outs[1:]:
        for name in ("rgb", "distance_m", "frame_count", "hull_uv", "hull_offsets"):
            np.testing.assert_array_equal(getattr(outs[0], name), getattr(other, name), err_msg=name)
