"""The plane-sweep depth: held-out frames (sources step past them, nothing else reads them) and the geometric
consistency test."""

import numpy as np

from pastel_core.estimate.accuracy import depth_abs_rel
from pastel_core.estimate.depth import PlaneSweepConfig, consistent_depth, multiview_depth, source_frames
from pastel_core.evaluate.holdout import holdout_indices


def test_plane_sweep_sources_step_past_held_out_frames():
    assert source_frames(0, 20, (-6, -3, 3, 6)) == [3, 6]
    assert source_frames(0, 20, (-6, -3, 3, 6), frozenset({3})) == [4, 6]
    assert source_frames(9, 20, (-6, -3, 3, 6), frozenset({3, 6, 12})) == [2, 5, 13, 15]
    assert source_frames(1, 3, (-6, 6), frozenset({0})) == [2]  # no offset lands: the nearest allowed
    assert source_frames(0, 2, (3,), frozenset({1})) == []


def test_no_training_frames_depth_reads_a_held_out_frame(demo_train):
    """Replacing the held-out frames by noise changes no other frame's plane-sweep depth."""
    rgb = demo_train["rgb"][:10]
    K, poses = demo_train["K"][:10], demo_train["cam_from_world"][:10]
    held = frozenset(holdout_indices(10, 4))
    assert held == {2, 6}
    noisy = rgb.copy()
    noisy[sorted(held)] = np.random.default_rng(0).integers(0, 256, noisy[sorted(held)].shape, dtype=np.uint8)
    cfg = PlaneSweepConfig(num_planes=12)
    clean, _ = multiview_depth(rgb, K, poses, None, cfg, near_far=(1.0, 12.0), excluded=held)
    other, _ = multiview_depth(noisy, K, poses, None, cfg, near_far=(1.0, 12.0), excluded=held)
    train = [i for i in range(10) if i not in held]
    np.testing.assert_array_equal(clean[train], other[train])
    leaky, _ = multiview_depth(noisy, K, poses, None, cfg, near_far=(1.0, 12.0))  # the check can fail
    assert not np.array_equal(clean[train], leaky[train])


def test_geometric_consistency_keeps_true_depth_and_drops_a_wrong_patch(demo_train):
    """With the true depth every static pixel its neighbours see is confirmed; a patch of one frame pushed
    10% further is not, and nothing else changes."""
    depth = demo_train["depth"][:6].astype(np.float32)
    K, poses = demo_train["K"][:6], demo_train["cam_from_world"][:6]
    static = ~demo_train["mask"][:6]
    confident = np.ones(depth.shape, bool)
    cfg = PlaneSweepConfig()
    kept = consistent_depth(depth, confident, K, poses, cfg)
    assert kept[static].mean() > 0.9
    wrong = depth.copy()
    wrong[3, 40:60, 60:90] *= 1.1
    dropped = consistent_depth(wrong, confident, K, poses, cfg)
    assert not dropped[3, 42:58, 62:88].any()
    np.testing.assert_array_equal(dropped[3, 80:], kept[3, 80:])
    assert consistent_depth(wrong, confident, K, poses, cfg.model_copy(update={"consistency_min": 0}))[3].all()


def test_geometric_consistency_lowers_the_plane_sweep_error(demo_train):
    """On the demo frames with their true cameras, the filled depth of the static room is closer to the truth
    with the test than without it."""
    rgb, truth = demo_train["rgb"][:12], demo_train["depth"][:12]
    K, poses = demo_train["K"][:12], demo_train["cam_from_world"][:12]
    static = ~demo_train["mask"][:12] & (truth > 0)
    errors = {}
    for label, minimum in (("without", 0), ("with", 2)):
        cfg = PlaneSweepConfig(num_planes=48, consistency_min=minimum)
        depth, _ = multiview_depth(rgb, K, poses, None, cfg, near_far=(0.5, 12.0))
        errors[label] = depth_abs_rel(depth, truth, static)
    assert errors["with"] < 0.9 * errors["without"], errors
