"""The rotation-only fallback on frames related by known rotations, and on the real cockatoo video; the
parallax that decides whether it may be taken, against the true correspondences of a real RGB-D sequence."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.estimate.masks import rigid_flow
from pastel_core.estimate.poses import ColmapConfig
from pastel_core.estimate.rotation import clip_parallax, project_to_rotation, rotation_only_poses, sift_features
from pastel_core.estimate.stage import EstimateConfig, estimate_stage
from pastel_core.evaluate.holdout import HoldoutConfig
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import axis_angle_to_rotmat
from pastel_core.scenes.casual import CasualConfig
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth import export

DATA = Path(__file__).resolve().parents[1] / "data"


def _rot(axis_angle):
    return axis_angle_to_rotmat(torch.tensor(axis_angle, dtype=torch.float64)).numpy()


def test_project_to_rotation():
    r = _rot([0.2, -0.1, 0.4])
    np.testing.assert_allclose(project_to_rotation(1.0001 * r + 1e-4), r, atol=1e-3)
    assert np.linalg.det(project_to_rotation(np.diag([1.0, 1.0, -1.0]))) > 0


def _turned(steps):
    """A real photo as seen by a camera that turns by ``steps`` (axis-angle each), and the true rotations."""
    photo = read_png(DATA / "rgbd" / "TUM_color.png")[..., :3]
    K = intrinsics_matrix(525.0, 525.0, 319.5, 239.5).numpy()
    truth = [np.eye(3)]
    frames = [photo]
    for step in steps:
        truth.append(_rot(step) @ truth[-1])
        H = K @ truth[-1] @ np.linalg.inv(K)  # frame 0's pixels into the turned camera
        frames.append(cv2.warpPerspective(photo, H, (640, 480), flags=cv2.INTER_LINEAR))
    return np.stack(frames), K, truth


def test_rotations_of_a_camera_that_only_turns_are_recovered():
    frames, K, truth = _turned([[0.0, np.radians(3.0), 0.0], [np.radians(2.0), 0.0, np.radians(1.0)]])
    result = rotation_only_poses(frames, K[None].repeat(3, 0))
    for estimate, true in zip(result.cam_from_world[:, :3, :3], truth, strict=True):
        angle = np.degrees(np.arccos(np.clip((np.trace(estimate.T @ true) - 1) / 2, -1, 1)))
        assert angle < 0.1
    np.testing.assert_allclose(result.cam_from_world[:, :3, 3], 0.0)
    assert result.num_held == 0


def _true_parallax(features, depth, K, poses, gap):
    """The parallax of the true correspondences (depth and poses) at frame i's SIFT keypoints, measured as
    ``clip_parallax`` defines it, median over the pairs ``gap`` apart (a fraction of the 640 px side)."""
    values = []
    for i in range(len(depth) - gap):
        flow = rigid_flow(depth[i], K, K, poses[i + gap] @ np.linalg.inv(poses[i]))
        a = np.array([k.pt for k in features[i][0]])
        x, y = np.round(a).astype(int).T
        b = a + flow[y, x]
        ok = (depth[i][y, x] > 0) & np.isfinite(b).all(1) & (b >= 0).all(1) & (b[:, 0] < 640) & (b[:, 1] < 480)
        H, _ = cv2.findHomography(a[ok], b[ok], cv2.LMEDS)
        values.append(np.median(np.linalg.norm(cv2.perspectiveTransform(a[ok][None], H)[0] - b[ok], axis=1)))
    return float(np.median(values)) / 640


def test_parallax_is_noise_for_a_turning_camera_and_the_true_geometry_s_for_a_moving_one(icl):
    turning, _, _ = _turned([[0.0, np.radians(2.0), 0.0]] * 4)
    still = clip_parallax(sift_features(turning), 640)
    # 0.014% (0.09 px, the warps' resampling): a tenth of the limit leaves room for other CPUs' SIFT
    assert set(still.by_gap) == {1, 2} and still.largest[1] < 0.1 * EstimateConfig().rotation_max_parallax
    rgb, depth, Ks, poses = icl
    K = Ks[0]
    features = sift_features(rgb)
    moving = clip_parallax(features, 640)
    assert moving.pairs == {1: 4, 2: 3, 4: 1, 8: 0} and set(moving.by_gap) == {1, 2}  # gap 4: one pair, no figure
    for gap in (1, 2):  # within half of the truth's (0.12% of the side one frame apart; measured +23% and -9%:
        # the matched keypoints are a subset of those the truth is measured at)
        assert moving.by_gap[gap] == pytest.approx(_true_parallax(features, depth, K, poses, gap), rel=0.5)
    assert moving.by_gap[2] > 1.2 * moving.by_gap[1]  # it grows with the baseline (the truth's: 2x); noise would not
    assert "frames apart" in moving.describe() and clip_parallax(features[:1], 640).describe() == "not measured"


def test_a_real_handheld_turning_shot_passes_the_parallax_gate(tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    scene = ingest_stage(describe_scene(DATA / "video" / "realshort.mp4"),
                         IngestConfig(casual=CasualConfig(max_side_px=160)), store)
    parallax = clip_parallax(sift_features(np.asarray(store.get_array(scene.splits["train"].rgb))), 160)
    assert set(parallax.by_gap) == {1, 2, 4, 8}
    assert parallax.largest[1] < EstimateConfig().rotation_max_parallax


def test_a_moving_camera_that_sfm_cannot_place_is_refused_not_modelled_as_turning(demo_train, tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    folder = export.export_images(demo_train["root"], tmp_path / "frames")  # the demo's camera moves on an arc
    # every other frame: 24 frames at 160x120, parallax 0.8% of the side 8 frames apart (0.33% at 1)
    scene = ingest_stage(describe_scene(folder), IngestConfig(casual=CasualConfig(frame_step=2)), store)
    failing = ColmapConfig(init_min_inliers=100_000, min_side_px=0)  # SfM finds no initial pair (no upsampling)
    with pytest.raises(StageError, match=r"does not only turn: its static matches \d frames apart leave a "
                                         r"parallax of \d\.\d\d% .*estimate\.rotation_max_parallax=1"):
        estimate_stage(scene, EstimateConfig(colmap=failing), HoldoutConfig(), store)
    forced = estimate_stage(scene, EstimateConfig(colmap=failing, rotation_max_parallax=1), HoldoutConfig(), store)
    assert forced.poses_method == "rotation_only" and "frames apart; median homography" in forced.estimated["poses"]
    assert not forced.camera_check.trusted  # what the fallback makes of a moving camera, flagged after the fact


def test_a_blank_clip_is_a_clear_error():
    with pytest.raises(StageError, match="share no usable correspondence"):
        rotation_only_poses(np.full((4, 60, 80, 3), 90, np.uint8), None, "blank")


def test_the_cockatoo_video_falls_back_to_a_rotating_camera(tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    cfg = IngestConfig(casual=CasualConfig(frame_step=10, max_frames=16, max_side_px=240))
    scene = ingest_stage(describe_scene(DATA / "video" / "cockatoo.mp4"), cfg, store)
    # its parallax, from SIFT matches that lie mostly on the bird, is 0.26 to 0.52% of the side depending on the
    # frame step and size: it straddles the gate, which this test is not about
    out = estimate_stage(scene, EstimateConfig(rotation_max_parallax=1), HoldoutConfig(), store)
    assert out.estimated["poses"].startswith("rotation-only fallback (structure from motion registered")
    assert out.estimated["depth"] == "constant (rotation only)" and not out.metric_scale
    assert (out.poses_method, out.registered_fraction) == ("rotation_only", 0.0)
    assert out.camera_check is not None and len(out.camera_check.residual_px) == out.splits["train"].num_frames
    train = out.splits["train"]
    poses = store.get_array(train.cam_from_world)
    np.testing.assert_allclose(poses[:, :3, 3], 0.0)
    np.testing.assert_allclose(poses[:, :3, :3] @ poses[:, :3, :3].transpose(0, 2, 1), np.eye(3)[None].repeat(16, 0),
                               atol=1e-9)
    masks = store.get_array(train.dynamic_mask)
    assert 0.05 < masks.mean() < 0.95  # the bird moves; the room does not
