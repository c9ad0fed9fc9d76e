"""The plane-sweep depth with held-out frames: sources step past them, and nothing else reads them."""

import numpy as np

from pastel_core.estimate.depth import PlaneSweepConfig, multiview_depth, source_frames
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
