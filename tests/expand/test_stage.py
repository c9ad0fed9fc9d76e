"""The expand stage on the ``tiny`` synthetic scene: a trajectory's first
step is an input camera, so its warp must reproduce that frame; the moving
object comes from the step's own source frame, unvoxelised."""

import cv2
import numpy as np
import pytest
import torch

from pastel_core.expand.cloud import load_static_cloud
from pastel_core.expand.stage import ExpandConfig, expand_stage, load_frames, static_cloud
from pastel_core.fileio.video import read_video


@pytest.fixture(scope="module")
def expanded(tiny_expanded):
    return tiny_expanded.scene, tiny_expanded.plan, tiny_expanded.expanded, tiny_expanded.store


def test_first_step_reproduces_the_input_frame(expanded):
    """Step 0 is an input camera showing its own frame (frame 0 under the video schedule, c_m from c_m)."""
    scene, plan, art, store = expanded
    train = scene.splits["train"]
    frames, masks, depths = (store.get_array(r) for r in (train.rgb, train.dynamic_mask, train.depth_m))
    for record, warped in zip(plan.trajectories, art.trajectories, strict=True):
        t0 = record.source_frames[0]
        assert t0 in (0, record.start_frame)
        frame0 = frames[t0].astype(np.float64)
        moving0 = masks[t0] & (depths[t0] > 0)
        assert moving0.any()
        rgb, valid = store.get_array(warped.rgb)[0], store.get_array(warped.valid)[0]
        assert valid.mean() > 0.95
        mse = ((rgb.astype(np.float64) - frame0)[valid] ** 2).mean()
        # 1-pixel voxels average tiny's 32 x 24 textures (18 dB); a wrong frame or pose scores about 10.
        assert 10 * np.log10(255**2 / mse) > 16
        exact = (rgb == frame0.astype(np.uint8)).all(-1)
        assert exact[moving0 & valid].mean() > 0.9  # moving points are the frame's own pixels
        assert warped.invisible_fraction[0] == pytest.approx(1 - valid.mean())


def test_outputs_are_consistent_and_previews_play(expanded, tmp_path):
    scene, plan, art, store = expanded
    train = scene.splits["train"]
    assert art.stats.num_static_cloud <= art.stats.num_after_voxels <= art.stats.num_static_points
    assert art.stats.points_splatted > 0
    for record, warped in zip(plan.trajectories, art.trajectories, strict=True):
        rgb, valid, depth = (store.get_array(r) for r in (warped.rgb, warped.valid, warped.depth_m))
        steps = len(record.source_frames)
        assert rgb.shape == (steps, train.height, train.width, 3)
        assert ((depth > 0) == valid).all() and (rgb[~valid] == 0).all()
        cap = cv2.VideoCapture(str(store.path_of(warped.preview)))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == steps
        cap.release()
        lossless = read_video(store.path_of(warped.video), *rgb.shape[1:3])
        np.testing.assert_array_equal(lossless, rgb)  # exact, invalid pixels black


def test_without_view_expansion_only_the_frames_own_points_are_warped(expanded):
    """Table 4 'w/o view expansion': no merged static cloud, so more of each view is invisible."""
    scene, plan, art, store = expanded
    alone = expand_stage(scene, plan, ExpandConfig(merge_static=False), store)
    merged_invisible = np.mean([np.mean(t.invisible_fraction) for t in art.trajectories])
    alone_invisible = np.mean([np.mean(t.invisible_fraction) for t in alone.trajectories])
    assert alone_invisible > merged_invisible + 0.01
    # step 0 shows frame t_0 from its own camera: its own points cover it as the merged cloud does
    first = plan.trajectories[0]
    valid_alone = store.get_array(alone.trajectories[0].valid)[0]
    valid_merged = store.get_array(art.trajectories[0].valid)[0]
    assert valid_alone.mean() > 0.9 * valid_merged.mean(), first.index


def test_the_static_cloud_is_published_once_exactly(expanded):
    """The cloud the fit reads back is the merge itself, bit for bit, and a variant of the expansion that
    does not touch the merge publishes the very same cloud (so the fit's cache key is shared)."""
    scene, plan, art, store = expanded
    merged, stats = static_cloud(load_frames(scene, store), ExpandConfig())
    loaded = load_static_cloud(art.static_cloud, store)
    for name in ("points_in_world", "rgb", "spacing_m"):
        assert torch.equal(getattr(loaded, name), getattr(merged, name)), name
    assert art.static_cloud.num_points == stats.num_after_outliers == art.stats.num_static_cloud
    variant = expand_stage(scene, plan, ExpandConfig(max_footprint_px=5, footprint_coverage=2.0), store)
    assert variant.static_cloud == art.static_cloud
    assert variant.trajectories != art.trajectories


def test_every_evaluation_view_is_warped(expanded):
    """val and beyond are warped like trajectory views, each at the training frame nearest its time: where a
    val view is covisible with the training frames, the warp shows what the val camera saw."""
    scene, plan, art, store = expanded
    assert set(art.evaluation) == {"val", "beyond"}
    val = scene.splits["val"]
    rgb, valid = store.get_array(art.evaluation["val"].rgb), store.get_array(art.evaluation["val"].valid)
    assert rgb.shape == (val.num_frames, val.height, val.width, 3) and (rgb[~valid] == 0).all()
    truth, covisible = store.get_array(val.rgb), store.get_array(val.covisible)
    seen = valid & covisible
    mse = ((rgb.astype(np.float64) - truth)[seen] ** 2).mean()
    assert seen.mean() > 0.3
    # 18 dB on tiny (1-pixel voxels average its textures, as for a trajectory's first step); a wrong camera or
    # a wrong time scores about 10
    assert 10 * np.log10(255**2 / mse) > 15
