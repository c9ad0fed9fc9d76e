"""The rotation-only fallback on frames related by known rotations, and on the real cockatoo video."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.estimate.rotation import project_to_rotation, rotation_only_poses
from pastel_core.estimate.stage import EstimateConfig, estimate_stage
from pastel_core.evaluate.holdout import HoldoutConfig
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import axis_angle_to_rotmat
from pastel_core.scenes.casual import CasualConfig
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage

DATA = Path(__file__).resolve().parents[1] / "data"


def _rot(axis_angle):
    return axis_angle_to_rotmat(torch.tensor(axis_angle, dtype=torch.float64)).numpy()


def test_project_to_rotation():
    r = _rot([0.2, -0.1, 0.4])
    np.testing.assert_allclose(project_to_rotation(1.0001 * r + 1e-4), r, atol=1e-3)
    assert np.linalg.det(project_to_rotation(np.diag([1.0, 1.0, -1.0]))) > 0


def test_rotations_of_a_camera_that_only_turns_are_recovered():
    photo = read_png(DATA / "rgbd" / "TUM_color.png")[..., :3]
    K = intrinsics_matrix(525.0, 525.0, 319.5, 239.5).numpy()
    steps = [_rot([0.0, np.radians(3.0), 0.0]), _rot([np.radians(2.0), 0.0, np.radians(1.0)])]
    truth = [np.eye(3)]
    frames = [photo]
    for step in steps:
        truth.append(step @ truth[-1])
        H = K @ truth[-1] @ np.linalg.inv(K)  # frame 0's pixels into the turned camera
        frames.append(cv2.warpPerspective(photo, H, (640, 480), flags=cv2.INTER_LINEAR))
    result = rotation_only_poses(np.stack(frames), K[None].repeat(3, 0))
    for estimate, true in zip(result.cam_from_world[:, :3, :3], truth, strict=True):
        angle = np.degrees(np.arccos(np.clip((np.trace(estimate.T @ true) - 1) / 2, -1, 1)))
        assert angle < 0.1
    np.testing.assert_allclose(result.cam_from_world[:, :3, 3], 0.0)
    assert result.num_held == 0


def test_a_blank_clip_is_a_clear_error():
    with pytest.raises(StageError, match="share no usable correspondence"):
        rotation_only_poses(np.full((4, 60, 80, 3), 90, np.uint8), None, "blank")


def test_the_cockatoo_video_falls_back_to_a_rotating_camera(tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    cfg = IngestConfig(casual=CasualConfig(frame_step=10, max_frames=16, max_side_px=240))
    scene = ingest_stage(describe_scene(DATA / "video" / "cockatoo.mp4"), cfg, store)
    out = estimate_stage(scene, EstimateConfig(), HoldoutConfig(), store)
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
