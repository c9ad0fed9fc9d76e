"""The DyCheck loader on the real paper-windmill metadata, as its authors ship it."""

import json

import pytest
import torch

from pastel_core.fileio.dycheck import DycheckSceneJson, read_camera, read_model
from pastel_core.geometry import se3
from pastel_core.scenes.dycheck import open_dycheck
from pastel_core.scenes.summary import summarize_scene


@pytest.fixture(scope="module")
def windmill(windmill_meta):
    return open_dycheck(windmill_meta, factor=2)


def test_counts_and_static_val_cameras(windmill):
    train, val = windmill.splits["train"], windmill.splits["val"]
    assert len(train.item_ids) == 277 and len(val.item_ids) == 419
    assert set(train.camera_ids) == {0} and set(val.camera_ids) == {1, 2}
    for cam in (1, 2):
        poses = val.cam_from_world[torch.tensor(val.camera_ids) == cam]
        assert len(poses) > 100 and torch.equal(poses, poses[0].expand_as(poses))
    assert train.cam_from_world[:, :3, 3].std(0).norm() > 1e-3  # the handheld camera moves
    assert "beyond" not in windmill.splits


def test_first_camera_and_evaluation_size(windmill):
    train = windmill.splits["train"]
    first = torch.diag(torch.tensor([1.0, -1.0, -1.0, 1.0], dtype=torch.float64))
    assert torch.allclose(train.cam_from_world[0], first, atol=1e-8)
    assert (train.width, train.height) == (360, 480)  # DyCheck evaluates at factor 2
    # 1x principal point 358.8895 (corner origin) -> pastel 2x: (358.8895 - 0.5 + 0.5) / 2 - 0.5
    assert train.intrinsics[0, 0, 2].item() == pytest.approx(358.8895263671875 / 2 - 0.5)
    assert train.intrinsics[0, 0, 0].item() == pytest.approx(719.9471435546875 / 2)
    se3.check_rotation(train.cam_from_world[:, :3, :3], atol=1e-5)


def test_cameras_look_at_the_scene_lookat(windmill, windmill_meta):
    """A transposed orientation would point the cameras away from the subject:
    extra.json's lookat (normalised) must lie ahead of every camera, near the
    optical axis."""
    extra = json.loads((windmill_meta / "extra.json").read_text())
    scene = read_model(windmill_meta / "scene.json", DycheckSceneJson)
    lookat_world = torch.tensor(extra["lookat"], dtype=torch.float64) / scene.scale + torch.tensor(scene.center,
                                                                                                   dtype=torch.float64)
    for split in windmill.splits.values():
        p = se3.transform_points(split.cam_from_world, lookat_world.expand(len(split.item_ids), 1, 3))[:, 0]
        assert (p[:, 2] > 0).all()
        off_axis_deg = torch.rad2deg(torch.atan2(p[:, :2].norm(dim=-1), p[:, 2]))
        assert off_axis_deg.max() < 30.0


def test_normalisation_is_recorded_not_applied(windmill, windmill_meta):
    scene = read_model(windmill_meta / "scene.json", DycheckSceneJson)
    cam = read_camera(windmill_meta, "1_00000")
    normalized_from_world = windmill.normalized_from_world.matrix()
    got = se3.transform_points(normalized_from_world, torch.tensor([cam.position], dtype=torch.float64))[0]
    position = torch.tensor(cam.position, dtype=torch.float64)
    expected = (position - torch.tensor(scene.center, dtype=torch.float64)) * scene.scale
    assert torch.allclose(got, expected, atol=1e-12)
    assert windmill.near_m == pytest.approx(scene.near / scene.scale)
    assert windmill.world_up[1] > 0.98  # roughly y-up, as DyCheck's iPhone captures


def test_factor_one(windmill_meta):
    scene = open_dycheck(windmill_meta, factor=1, splits=("train",))
    assert (scene.splits["train"].width, scene.splits["train"].height) == (720, 960)


def test_summary_reports_missing_images(windmill_meta):
    summary = summarize_scene(windmill_meta)
    assert summary.splits["val"].static_camera_ids == (1, 2)
    assert summary.splits["train"].files_present["rgb"] == 0  # upstream ships no images in git
    assert summary.source.num_files == 702
