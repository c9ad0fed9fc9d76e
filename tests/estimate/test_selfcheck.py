"""The cameras' self-check: the residual flow is small with the true cameras of a real RGB-D sequence and
large with wrong ones, it pairs frames and composes poses the right way, and it measures only static
pixels."""

import numpy as np
import torch

from pastel_core.estimate.flow import make_flow
from pastel_core.estimate.masks import rigid_flow
from pastel_core.estimate.selfcheck import camera_check, residual_flow
from pastel_core.geometry.se3 import axis_angle_to_rotmat

MAX_RELATIVE, MIN_USED = 0.005, 0.3  # the defaults of EstimateConfig


def _check(rgb, depth, K, poses, dynamic=None):
    return camera_check(rgb, depth, K, poses, dynamic, make_flow("dis", None), MAX_RELATIVE, MIN_USED)


def test_the_true_cameras_of_a_real_sequence_are_trusted_and_wrong_ones_are_not(icl):
    rgb, depth, K, poses = icl
    truth = _check(rgb, depth, K, poses)
    assert truth.trusted and truth.median_px < 0.5 and truth.used_fraction > 0.6  # 0.19 px, 81% measured
    assert len(truth.residual_px) == 5 and "trusted: residual flow" in truth.summary
    rng = np.random.default_rng(0)
    turned = poses.copy()
    for i in range(5):  # 0.5 degree per axis: the error of a drifting pose
        turned[i, :3, :3] = axis_angle_to_rotmat(torch.from_numpy(rng.normal(0, np.radians(0.5), 3))).numpy() @ \
            turned[i, :3, :3]
    wrong = _check(rgb, depth, K, turned)
    assert not wrong.trusted and wrong.relative > MAX_RELATIVE and wrong.summary.startswith("NOT TRUSTED")
    # depth twice too far for the cameras' translation: inconsistent, flagged
    assert not _check(rgb, depth * 2, K, poses).trusted


def test_frames_are_paired_and_poses_composed_the_right_way(icl):
    """With a 'measured' flow that is the true rigid flow, the residual is exactly zero: frame i is paired
    with i + 1 (the last with i - 1) and the flow implied from i to j uses cam_j @ inverse(cam_i)."""
    rgb, depth, K, poses = icl
    index = {frame.tobytes(): i for i, frame in enumerate(rgb)}

    def exact_flow(a, b):
        i, j = index[a.tobytes()], index[b.tobytes()]
        return np.nan_to_num(rigid_flow(depth[i], K[i], K[j], poses[j] @ np.linalg.inv(poses[i])), nan=1e6)

    residual, used = residual_flow(rgb, depth, K, poses, None, exact_flow)
    assert np.all(used > 0.5)
    np.testing.assert_allclose(residual, 0.0, atol=1e-3)


def test_only_static_pixels_are_measured(icl):
    rgb, depth, K, poses = icl
    everything_moves = np.ones(depth.shape, bool)
    check = _check(rgb, depth, K, poses, everything_moves)
    assert check.median_px is None and not check.trusted and "no static pixel" in check.summary
    few = np.ones(depth.shape, bool)
    few[:, 140:340, 220:420] = False  # 13% of the frame static: cameras that explain so little are not trusted
    sparse = _check(rgb, depth, K, poses, few)
    assert sparse.median_px is not None and sparse.used_fraction < MIN_USED and not sparse.trusted
