"""Dynamic masks from flow against camera motion: the geometry on analytic cases, the result on a scene."""

import numpy as np

from pastel_core.estimate.accuracy import iou
from pastel_core.estimate.flow import DisFlow
from pastel_core.estimate.masks import depth_segments, dynamic_masks, forward_backward_ok, rigid_flow
from pastel_core.geometry.camera import intrinsics_matrix

K = intrinsics_matrix(100.0, 100.0, 31.5, 23.5).numpy()


def test_rigid_flow_of_a_sideways_step_is_minus_f_t_over_z():
    depth = np.full((48, 64), 4.0, np.float32)
    j_from_i = np.eye(4)
    j_from_i[0, 3] = -0.2  # camera j is 0.2 m to the right: points move left in its image
    flow = rigid_flow(depth, K, K, j_from_i)
    np.testing.assert_allclose(flow[..., 0], -100.0 * 0.2 / 4.0, atol=1e-5)
    np.testing.assert_allclose(flow[..., 1], 0.0, atol=1e-5)
    assert np.isnan(rigid_flow(np.zeros_like(depth), K, K, j_from_i)).all()  # invalid depth


def test_rigid_flow_of_identity_is_zero():
    depth = np.random.default_rng(0).uniform(1, 5, (48, 64)).astype(np.float32)
    np.testing.assert_allclose(rigid_flow(depth, K, K, np.eye(4)), 0.0, atol=1e-4)


def test_forward_backward_check():
    forward = np.zeros((20, 30, 2), np.float32)
    forward[..., 0] = 2.0
    ok = forward_backward_ok(forward, -forward)
    assert ok[:, :27].all() and not ok[:, 29].any()  # landing outside the image fails
    assert not forward_backward_ok(forward, np.zeros_like(forward)).any()


def test_depth_segments_split_at_depth_steps():
    depth = np.full((10, 10), 2.0)
    depth[3:6, 3:6] = 1.0
    labels = depth_segments(depth, 0.04)
    assert len(np.unique(labels)) == 2 and len(np.unique(labels[3:6, 3:6])) == 1


def test_masks_match_the_moving_objects_of_the_demo_scene(demo_train):
    d = {k: v[:24] for k, v in demo_train.items() if k != "root"}  # half the clip keeps the test short
    estimate = dynamic_masks(d["rgb"], d["depth"], d["K"], d["cam_from_world"], DisFlow())
    score = iou(estimate, d["mask"])
    assert score > 0.75, score  # 0.88 measured on all 48 frames
    raw = dynamic_masks(d["rgb"], d["depth"], d["K"], d["cam_from_world"], DisFlow(), segment_fraction=0.0)
    assert iou(raw, d["mask"]) < score  # the depth-segment pooling is what gets it there
