"""The merged static cloud and the moving points, on hand-made frames."""

import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.expand.points import Frames, auto_voxel_size, merge_static_cloud, moving_points, thin_cloud
from pastel_core.expand.warp import SplatPoints, splat_points
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import make_transform

F64 = torch.float64
W, H = 24, 16
K = intrinsics_matrix(20.0, 20.0, (W - 1) / 2, (H - 1) / 2).to(F64)


def _frames(num=2, mask=True) -> Frames:
    rng = np.random.default_rng(0)
    depth = rng.uniform(2.0, 3.0, (num, H, W)).astype(np.float32)
    depth[:, 0, 0] = 0.0  # invalid
    dyn = np.zeros((num, H, W), bool)
    dyn[:, 5:9, 10:14] = True
    cams = torch.stack([make_transform(torch.eye(3, dtype=F64), torch.tensor([0.3 * t, 0.0, 0.0], dtype=F64))
                        for t in range(num)])
    rgb = rng.integers(0, 256, (num, H, W, 3), dtype=np.uint8)
    return Frames(rgb, depth, dyn if mask else None, cams, K.expand(num, 3, 3).contiguous())


def test_a_single_frame_reprojects_exactly_without_averaging():
    frames = _frames(num=1)
    cloud, stats = merge_static_cloud(frames, voxel_size_m=1e-4, outlier_neighbours=0)
    static = ~frames.dynamic_mask[0] & (frames.depth_m[0] > 0)
    assert stats.num_static_points == stats.num_after_voxels == stats.num_after_outliers == int(static.sum())
    both = SplatPoints.concat([cloud, moving_points(frames, 0)])
    view = splat_points(both, frames.cam_from_world[0], K, W, H, max_radius_px=0)
    valid = frames.depth_m[0] > 0
    np.testing.assert_array_equal(view.valid.numpy(), valid)
    np.testing.assert_array_equal(view.rgb.numpy()[valid], frames.rgb[0][valid])
    np.testing.assert_allclose(view.depth_m.numpy()[valid], frames.depth_m[0][valid], rtol=1e-5)
    # Each point stands for at least its source pixel's footprint z / f.
    assert torch.all(cloud.spacing_m >= torch.from_numpy(frames.depth_m[0][static] / 20.0).min() - 1e-6)


def test_voxels_merge_frames_and_average_colours():
    frames = _frames(num=2)
    voxel = 10.0  # one voxel for everything: the mean of all static points and colours
    cloud, stats = merge_static_cloud(frames, voxel_size_m=voxel, outlier_neighbours=0)
    assert stats.num_after_voxels == 1
    static = ~frames.dynamic_mask & (frames.depth_m > 0)
    assert stats.num_static_points == int(static.sum())
    expected = frames.rgb[static].astype(np.float64).mean(0)  # both frames in one chunk
    np.testing.assert_allclose(cloud.rgb[0].numpy(), np.round(expected), atol=1)
    assert float(cloud.spacing_m[0]) == voxel


def test_the_cloud_depends_on_how_many_frames_are_merged_at_once():
    """Each chunk of frames is voxel-averaged before the chunks are: with frames of unequal static pixel
    counts, one frame per chunk weighs the frames equally, one chunk weighs the points equally. So
    ``expand.chunk_frames`` is not a performance-only setting and stays in the stage's cache key."""
    frames = _frames(num=2)
    frames.dynamic_mask[1, :, : W // 2] = True  # the second frame has about half the static pixels
    static = ~frames.dynamic_mask & (frames.depth_m > 0)
    together, _ = merge_static_cloud(frames, voxel_size_m=10.0, chunk_frames=2, outlier_neighbours=0)
    apart, _ = merge_static_cloud(frames, voxel_size_m=10.0, chunk_frames=1, outlier_neighbours=0)
    per_point = frames.rgb[static].astype(np.float64).mean(0)
    per_frame = np.mean([frames.rgb[t][static[t]].astype(np.float64).mean(0) for t in range(2)], axis=0)
    np.testing.assert_allclose(together.rgb[0].numpy(), np.round(per_point), atol=1)
    np.testing.assert_allclose(apart.rgb[0].numpy(), np.round(per_frame), atol=1)
    assert not torch.allclose(together.points_in_world, apart.points_in_world)


def test_moving_points_are_the_masked_pixels_only_and_none_without_a_mask():
    frames = _frames()
    moving = moving_points(frames, 1)
    assert len(moving.points_in_world) == int((frames.dynamic_mask[1] & (frames.depth_m[1] > 0)).sum())
    assert len(moving_points(_frames(mask=False), 1).points_in_world) == 0
    assert merge_static_cloud(_frames(mask=False), 1e-4, outlier_neighbours=0)[1].num_static_points == 2 * (H * W - 1)


def test_bad_voxel_and_empty_input_are_refused():
    with pytest.raises(ValueError, match="voxel"):
        merge_static_cloud(_frames(), 0.0)
    empty = _frames()
    empty = Frames(empty.rgb, np.zeros_like(empty.depth_m), None, empty.cam_from_world, empty.intrinsics)
    with pytest.raises(StageError, match="no training frame has a static pixel"):
        merge_static_cloud(empty, 0.01)
    assert auto_voxel_size(_frames(), 1.0) == pytest.approx(float(np.median(_frames().depth_m[:, ::8, ::8])) / 20, 0.3)


def _plane(side: int, spacing: float) -> SplatPoints:
    """A ``side x side`` grid of points on the plane z = 2, ``spacing`` apart; red on the left half."""
    u, v = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    xyz = np.stack([u.ravel() * spacing, v.ravel() * spacing, np.full(u.size, 2.0)], 1).astype(np.float32)
    rgb = np.zeros((u.size, 3), np.uint8)
    rgb[u.ravel() < side // 2, 0] = 255
    return SplatPoints(torch.from_numpy(xyz), torch.from_numpy(rgb), torch.full((u.size,), spacing))


def test_a_cloud_is_thinned_to_its_budget_on_a_coarser_grid():
    cloud = _plane(200, 0.01)  # 40,000 points
    assert thin_cloud(cloud, 40_000) is cloud  # it fits: as it is
    thinned = thin_cloud(cloud, 5_000)
    num = len(thinned.points_in_world)
    # at most the budget, and not far below it (the grid grows in steps of 10%: 1.1^2 fewer voxels a step)
    assert 5_000 / 1.1**2 / 1.2 <= num <= 5_000
    np.testing.assert_allclose(thinned.points_in_world[:, 2].numpy(), 2.0, atol=1e-6)  # still on the plane
    # the points still cover the plane: each stands for a patch of its voxel, which covers the plane's area
    assert float((thinned.spacing_m**2).sum()) >= 0.9 * (200 * 0.01) ** 2
    assert float(thinned.spacing_m.min()) > 0.01
    # colours are means of their voxel: the left half stays red, the right half black, a seam in between
    red = thinned.rgb[:, 0].numpy()
    left = thinned.points_in_world[:, 0].numpy() < 0.9
    right = thinned.points_in_world[:, 0].numpy() > 1.1
    assert (red[left] == 255).all() and (red[right] == 0).all()
    assert len(thin_cloud(cloud, 0).points_in_world) == 0
