"""The splat renderer on analytic cases: a fronto-parallel plane seen from
two known cameras lands where the plane-induced homography says, holes are
invalid (-1 in the paper's storage), footprints close the cracks of a
magnified view, and the z-buffer keeps the nearest point."""

import numpy as np
import torch

from pastel_core.expand.warp import SplatPoints, paper_video, splat_points
from pastel_core.geometry.camera import backproject_depth, intrinsics_matrix
from pastel_core.geometry.se3 import make_transform, se3_inverse

F64 = torch.float64
W, H, F, DEPTH = 40, 30, 35.0, 4.0
K = intrinsics_matrix(F, F, (W - 1) / 2, (H - 1) / 2).to(F64)
EYE = torch.eye(4, dtype=F64)


def _plane_points() -> SplatPoints:
    """The source view (identity camera) of a plane at z = DEPTH; colour encodes the source pixel."""
    pts = backproject_depth(torch.full((H, W), DEPTH, dtype=F64), K, se3_inverse(EYE)).reshape(-1, 3)
    v, u = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    rgb = torch.stack([u.reshape(-1), v.reshape(-1), torch.full((H * W,), 7)], -1).to(torch.uint8)
    return SplatPoints(pts.float(), rgb, torch.full((H * W,), DEPTH / F))


def _cam_at(centre) -> torch.Tensor:
    return make_transform(torch.eye(3, dtype=F64), -torch.tensor(centre, dtype=F64))


def test_plane_lands_on_the_homography_and_holes_are_invalid():
    shift_m = 0.8  # camera moves right: the plane moves left by F * shift / DEPTH = 7 pixels
    view = splat_points(_plane_points(), _cam_at([shift_m, 0.0, 0.0]), K, W, H, max_radius_px=0)
    dx = F * shift_m / DEPTH
    assert dx == 7.0
    rgb, valid = view.rgb.numpy(), view.valid.numpy()
    assert valid[:, : W - 7].all() and not valid[:, W - 7:].any()  # the uncovered strip is a hole
    v, u = np.mgrid[0:H, 0 : W - 7]
    np.testing.assert_array_equal(rgb[:, : W - 7, 0], u + 7)  # target pixel u shows source pixel u + 7
    np.testing.assert_array_equal(rgb[:, : W - 7, 1], v)
    np.testing.assert_allclose(view.depth_m.numpy()[valid], DEPTH, rtol=1e-6)
    paper = paper_video(rgb[None], valid[None])[0]
    assert (paper[:, W - 7:] == -1).all() and paper[:, : W - 7].min() >= 0 and paper.max() <= 1


def test_footprints_close_the_cracks_of_a_magnified_view():
    closer = _cam_at([0.0, 0.0, DEPTH / 2])  # twice as close: points land every other pixel
    bare = splat_points(_plane_points(), closer, K, W, H, max_radius_px=0)
    splat = splat_points(_plane_points(), closer, K, W, H)
    assert bare.valid.float().mean() < 0.3
    assert splat.valid.all()
    # Each pixel shows a source pixel within one of where the homography maps it.
    u = torch.arange(W, dtype=F64)
    expected_src_u = (u - (W - 1) / 2) / 2 + (W - 1) / 2
    assert (splat.rgb[H // 2, :, 0].double() - expected_src_u).abs().max() <= 1.0


def test_nearest_point_wins_whatever_the_order():
    near, far = torch.tensor([[0.0, 0.0, 2.0]]), torch.tensor([[0.0, 0.0, 5.0]])
    colours = {2.0: 200, 5.0: 50}
    for order in ([near, far], [far, near]):
        pts = torch.cat(order)
        rgb = torch.tensor([[colours[float(p[0, 2])]] * 3 for p in order], dtype=torch.uint8)
        view = splat_points(SplatPoints(pts, rgb, torch.full((2,), 0.01)), EYE, K, W, H)
        centre = int((H - 1) / 2 + 0.5), int((W - 1) / 2 + 0.5)  # floor(c + 1/2)
        assert int(view.rgb[centre][0]) == 200 and float(view.depth_m[centre]) == 2.0
        assert int(view.valid.sum()) == 1


def test_points_behind_or_outside_the_camera_are_dropped():
    pts = torch.tensor([[0.0, 0.0, -1.0], [100.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    view = splat_points(SplatPoints(pts, torch.zeros(3, 3, dtype=torch.uint8), torch.ones(3)), EYE, K, W, H)
    assert not view.valid.any()


def test_footprint_spread_matches_a_per_pixel_reference():
    from pastel_core.expand.warp import _spread_footprints

    gen = torch.Generator().manual_seed(3)
    h, w, r_max, tol = 9, 11, 3, 0.05
    depth = torch.rand(h, w, generator=gen) * 3 + 1
    depth[torch.rand(h, w, generator=gen) < 0.5] = torch.inf  # empty pixels
    winner = torch.arange(h * w).view(h, w)
    radius = torch.randint(0, r_max + 1, (h, w), generator=gen)
    radius[~torch.isfinite(depth)] = 0
    got_depth, got_winner = _spread_footprints(depth, winner, radius, r_max, tol)
    offsets = sorted(((dy, dx) for dy in range(-r_max, r_max + 1) for dx in range(-r_max, r_max + 1)
                      if (dy, dx) != (0, 0)), key=lambda o: (o[0] ** 2 + o[1] ** 2, o))
    for y in range(h):
        for x in range(w):
            best_d, best_w = float(depth[y, x]), int(winner[y, x])
            for dy, dx in offsets:
                qy, qx = y + dy, x + dx
                if 0 <= qy < h and 0 <= qx < w and int(radius[qy, qx]) >= max(abs(dy), abs(dx)):
                    cand = float(depth[qy, qx])
                    if cand / (1 - tol) < best_d:
                        best_d, best_w = cand, int(winner[qy, qx])
            assert float(got_depth[y, x]) == best_d and (best_d == float("inf") or int(got_winner[y, x]) == best_w)
