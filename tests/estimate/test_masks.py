"""Dynamic masks from flow against camera motion: the geometry on analytic cases, the result on a scene."""

import numpy as np

from pastel_core.estimate.accuracy import iou
from pastel_core.estimate.flow import DisFlow
from pastel_core.estimate.masks import depth_segments, dynamic_masks, forward_backward_ok, rigid_flow, static_residual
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


def test_static_residual_of_a_sideways_step_is_the_distance_to_the_disparity_interval():
    """Camera j 0.2 m to the right, depth 4 m: a static point at depth z moves by -f t / z = -20 / z px,
    horizontally. With tolerance e, any depth in [4 / (1 + e), 4 (1 + e)] is static: horizontal flows in
    [-20 (1 + e) / 4, -20 / (4 (1 + e))], and the residual is the distance to that interval."""
    depth = np.full((48, 64), 4.0, np.float32)
    j_from_i = np.eye(4)
    j_from_i[0, 3] = -0.2
    e = 1.0  # depths 2..8 m: flows -10 .. -2.5 px
    for mx, my, want in [(-5.0, 0.0, 0.0), (-10.0, 0.0, 0.0), (-2.5, 0.0, 0.0), (-12.0, 0.0, 2.0),
                         (-1.0, 0.0, 1.5), (3.0, 0.0, 5.5), (-5.0, 0.7, 0.7), (-12.0, 1.5, 2.5)]:
        measured = np.zeros((48, 64, 2), np.float32)
        measured[...] = (mx, my)
        residual, rigid = static_residual(measured, depth, K, K, j_from_i, e)
        np.testing.assert_allclose(residual, want, atol=1e-4, err_msg=f"flow ({mx}, {my})")
        np.testing.assert_allclose(rigid, np.broadcast_to((-5.0, 0.0), rigid.shape), atol=1e-4)
        # no tolerance: the distance to the one rigid flow
        exact, _ = static_residual(measured, depth, K, K, j_from_i, 0.0)
        np.testing.assert_allclose(exact, np.hypot(mx + 5.0, my), atol=1e-4)
    assert np.isnan(static_residual(measured, np.zeros_like(depth), K, K, j_from_i, e)[0]).all()


def test_static_residual_of_a_pure_rotation_does_not_depend_on_the_tolerance():
    """Without translation a static point's flow does not depend on its depth: every tolerance gives the
    distance to the one rigid flow."""
    depth = np.random.default_rng(1).uniform(1, 5, (48, 64)).astype(np.float32)
    angle = np.deg2rad(2.0)
    j_from_i = np.eye(4)
    j_from_i[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    measured = rigid_flow(depth, K, K, j_from_i) + np.float32([0.3, -0.4])
    for e in (0.0, 0.3, 3.0):
        residual, _ = static_residual(measured, depth, K, K, j_from_i, e)
        np.testing.assert_allclose(residual, 0.5, atol=1e-3)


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
    assert score > 0.9, score  # 0.99 measured on all 48 frames
    raw = dynamic_masks(d["rgb"], d["depth"], d["K"], d["cam_from_world"], DisFlow(), segment_fraction=0.0,
                        closing_px=0)
    assert iou(raw, d["mask"]) < score  # the depth-segment pooling is what gets it there
    # the earlier test, with the one-frame gap and thresholds of 1 px or 15% of the rigid flow
    loose = dynamic_masks(d["rgb"], d["depth"], d["K"], d["cam_from_world"], DisFlow(), gaps=(1, 2, 4), tau_px=1.0,
                          tau_rel=0.15)
    assert iou(loose, d["mask"]) < score - 0.05
