"""Simulated estimation noise for the robustness tables."""

import math

import numpy as np
import torch

from pastel_core.geometry.se3 import camera_centers, check_rotation, look_at
from pastel_core.scenes.perturb import noisy_depth, noisy_orientations
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage


def test_depth_noise_is_relative_and_keeps_invalid_pixels():
    rng = np.random.default_rng(0)
    depth = np.full((200, 300), 2.0, np.float32)
    depth[:10] = 0
    noisy = noisy_depth(depth, 0.05, rng)
    assert (noisy[:10] == 0).all() and (noisy[10:] > 0).all()
    assert abs(float(np.std(noisy[10:] / depth[10:])) - 0.05) < 0.002
    assert abs(float(np.mean(noisy[10:] / depth[10:])) - 1.0) < 0.002


def test_pose_noise_turns_cameras_about_their_centres():
    rng = np.random.default_rng(1)
    cams = torch.stack([look_at(torch.tensor([math.cos(a), 0.3, math.sin(a)], dtype=torch.float64) * 3,
                                torch.zeros(3, dtype=torch.float64), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
                        for a in np.linspace(0, 6, 2000)]).numpy()
    noisy = noisy_orientations(cams, 5.0, rng)
    check_rotation(torch.from_numpy(noisy[:, :3, :3]), atol=1e-9)
    np.testing.assert_allclose(camera_centers(torch.from_numpy(noisy)).numpy(),
                               camera_centers(torch.from_numpy(cams)).numpy(), atol=1e-9)
    rel = noisy[:, :3, :3] @ np.transpose(cams[:, :3, :3], (0, 2, 1))
    angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    # |w| of w ~ N(0, s^2 I3) follows a Maxwell law: RMS sqrt(3) s
    assert abs(math.sqrt(float(np.mean(angle ** 2))) / (math.sqrt(3) * 5.0) - 1) < 0.05


def test_ingest_perturbs_only_the_training_estimates(tiny_ingested, tiny_scene):
    clean, store = tiny_ingested
    noisy = ingest_stage(describe_scene(tiny_scene), IngestConfig(depth_noise_std=0.2, pose_noise_deg=20), store)
    for split in ("val", "beyond"):
        assert noisy.splits[split] == clean.splits[split]  # evaluation cameras keep their true poses
    train, clean_train = noisy.splits["train"], clean.splits["train"]
    assert train.depth_m.sha256 != clean_train.depth_m.sha256
    assert train.cam_from_world.sha256 != clean_train.cam_from_world.sha256
    assert train.rgb == clean_train.rgb
    again = ingest_stage(describe_scene(tiny_scene), IngestConfig(depth_noise_std=0.2, pose_noise_deg=20), store)
    assert again == noisy  # seeded
