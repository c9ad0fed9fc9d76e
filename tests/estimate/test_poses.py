"""pycolmap poses on a textured scene, their accuracy measure, and the failure path."""

import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.estimate.accuracy import centres, similarity_alignment, trajectory_error
from pastel_core.estimate.poses import ColmapConfig, estimate_poses
from pastel_core.geometry.se3 import axis_angle_to_rotmat


def _similar(cam_from_world, scale, rot, shift):
    """The same cameras in a world x' = s R x + t."""
    out = cam_from_world.copy()
    world_from_new = np.eye(4)
    world_from_new[:3, :3] = rot.T / scale
    world_from_new[:3, 3] = -rot.T @ shift / scale
    out = cam_from_world @ world_from_new
    out[:, :3, :] /= np.cbrt(np.linalg.det(out[:, :3, :3]))[:, None, None]  # keep R orthonormal, t / s
    return out


def test_similarity_alignment_recovers_a_known_transform():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(30, 3))
    rot = axis_angle_to_rotmat(torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64)).numpy()
    target = 2.5 * points @ rot.T + np.array([1.0, -2.0, 0.5])
    sim = similarity_alignment(points, target)
    np.testing.assert_allclose(sim[:3, :3], 2.5 * rot, atol=1e-9)
    np.testing.assert_allclose(sim[:3, 3], [1.0, -2.0, 0.5], atol=1e-9)


def test_trajectory_error_is_zero_for_a_similar_trajectory(demo_train):
    truth = demo_train["cam_from_world"]
    rot = axis_angle_to_rotmat(torch.tensor([0.1, 0.7, -0.3], dtype=torch.float64)).numpy()
    moved = _similar(truth, 0.3, rot, np.array([0.5, 1.0, -1.0]))
    np.testing.assert_allclose(centres(moved), 0.3 * centres(truth) @ rot.T + [0.5, 1.0, -1.0], atol=1e-9)
    err = trajectory_error(moved, truth)
    assert err.ate_rms < 1e-9 and err.rotation_deg < 1e-5 and err.scale == pytest.approx(1 / 0.3)


@pytest.mark.e2e  # SfM of 48 frames: 40 s
def test_colmap_registers_the_demo_frames(demo_train):
    d = demo_train
    result = estimate_poses(d["rgb"], None, ColmapConfig())
    assert result.num_registered == len(d["rgb"])
    assert result.num_pnp == 0 and result.mapped.all()  # under 100 frames: every frame mapped
    err = trajectory_error(result.cam_from_world, d["cam_from_world"])
    assert err.ate_fraction < 0.03, err  # 1.8% measured on all 48 frames
    assert err.rotation_deg < 0.5, err
    assert result.intrinsics[0, 0, 0] == pytest.approx(d["K"][0, 0, 0], rel=0.03)  # self-calibrated focal
    scale = result.metric_scale_from(d["depth"])
    # the true depth at the sparse points against the trajectory's scale: 5-10% apart at 160x120
    assert scale == pytest.approx(err.scale, rel=0.12)


def test_a_long_clip_is_mapped_from_keyframes_and_the_frames_between_registered_by_pnp(demo_train):
    d = demo_train
    count = 24  # at 160x120, matched sequentially (more than 8 frames) and keyframed (24 or more): seconds
    short = ColmapConfig(min_side_px=0, exhaustive_max_frames=8, keyframe_min_frames=count)
    every = estimate_poses(d["rgb"][:count], None, short.model_copy(update={"keyframe_parallax": 0.0}))
    result = estimate_poses(d["rgb"][:count], None, short)
    assert every.mapped.all() and every.num_pnp == 0
    assert result.registered.all() and 2 <= result.mapped.sum() < count and result.num_pnp > 0
    assert result.mapped[0] and result.mapped[-1]
    truth = d["cam_from_world"][:count]
    err, err_every = trajectory_error(result.cam_from_world, truth), trajectory_error(every.cam_from_world, truth)
    assert err.ate_fraction < max(0.03, 1.5 * err_every.ate_fraction), (err, err_every)
    # a frame registered by PnP sees its inlier model points in front of it, and their depth is as close to
    # the true depth as that of the keyframes' points (about 15% off at 160x120, once scaled)
    scale = result.metric_scale_from(d["depth"][:count])
    errors = []
    for i in range(count):
        uv, z = result.sparse[i]
        assert len(z) >= 30 and (z > 0).all()
        col, row = np.round(uv[:, 0]).astype(int).clip(0, 159), np.round(uv[:, 1]).astype(int).clip(0, 119)
        errors.append(np.median(np.abs(z * scale / d["depth"][i][row, col] - 1)))
    errors = np.array(errors)
    assert errors[~result.mapped].mean() < 1.2 * errors[result.mapped].mean(), errors


def test_colmap_on_a_textureless_clip_is_a_clear_error():
    flat = np.full((6, 96, 128, 3), 128, np.uint8)
    with pytest.raises(StageError, match="registered no frame of 6"):
        estimate_poses(flat, None, ColmapConfig(), "grey")


@pytest.mark.e2e  # two SfM runs of the demo frames: 15 s on 2 cores
def test_dynamic_masks_keep_features_off_moving_objects(demo_train):
    import cv2

    d = demo_train
    result = estimate_poses(d["rgb"][:16], None, ColmapConfig(), moving=d["mask"][:16])
    assert result.num_registered == 16
    inside = 0
    for (uv, _), mask in zip(result.sparse, d["mask"][:16], strict=True):
        core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # away from the edge
        col, row = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside += int(core[row, col].sum())
    assert inside == 0
