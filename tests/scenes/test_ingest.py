"""Ingest of the synthetic tiny scene: what is stored equals what the files
say, in pastel's conventions."""

import json

import numpy as np
import pytest
import torch

from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.geometry import camera, se3
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage


@pytest.fixture(scope="module")
def ingested(tiny_scene, tmp_path_factory):
    store = ArtifactStore(StoreSpec(root=tmp_path_factory.mktemp("store")))
    return ingest_stage(describe_scene(tiny_scene), IngestConfig(), store), store


def test_arrays_equal_the_files(ingested, tiny_scene):
    artifact, store = ingested
    train = artifact.splits["train"]
    rgb = store.get_array(train.rgb)
    depth = store.get_array(train.depth_m)
    assert rgb.shape == (train.num_frames, train.height, train.width, 3)
    i = train.num_frames // 2
    item = train.item_ids[i]
    np.testing.assert_array_equal(rgb[i], read_png(layout.rgb_path(tiny_scene, 2, item))[..., :3])
    np.testing.assert_array_equal(depth[i], np.load(layout.depth_path(tiny_scene, 2, item))[..., 0])
    mask = store.get_array(train.dynamic_mask)
    assert mask.dtype == np.bool_ and mask.any()
    for name in ("val", "beyond"):
        split = artifact.splits[name]
        assert store.get_array(split.covisible).shape == (split.num_frames, split.height, split.width)
        assert split.unseen is not None and split.depth_m is None


def test_conventions_of_the_stored_cameras(ingested, tiny_scene):
    artifact, store = ingested
    train = artifact.splits["train"]
    cam_from_world = torch.from_numpy(store.get_array(train.cam_from_world))
    K = torch.from_numpy(store.get_array(train.intrinsics))
    se3.check_rotation(cam_from_world[:, :3, :3], atol=1e-9)
    raw = json.loads(layout.camera_path(tiny_scene, train.item_ids[0]).read_text())
    assert torch.allclose(se3.camera_centers(cam_from_world[0]), torch.tensor(raw["position"], dtype=torch.float64))
    # 1x corner-origin principal point -> pastel factor 2
    assert K[0, 0, 2].item() == pytest.approx((raw["principal_point"][0] - 0.5 + 0.5) / 2 - 0.5)
    assert (train.width, train.height) == camera.scaled_image_size(*raw["image_size"], 2)


def test_stored_depth_is_consistent_across_frames(ingested):
    """Static surface seen by two training frames: back-projecting one frame's
    depth and projecting into another lands on the same depth (metres, z)."""
    artifact, store = ingested
    train = artifact.splits["train"]
    depth = torch.from_numpy(store.get_array(train.depth_m)).double()
    mask = torch.from_numpy(store.get_array(train.dynamic_mask))
    cam_from_world = torch.from_numpy(store.get_array(train.cam_from_world))
    K = torch.from_numpy(store.get_array(train.intrinsics))
    a, b = 0, 3
    pts = camera.backproject_depth(depth[a], K[a], se3.se3_inverse(cam_from_world[a]))
    keep = (depth[a] > 0) & ~mask[a]
    pts_b = se3.transform_points(cam_from_world[b], pts[keep])
    uv, z = camera.project(pts_b, K[b])
    u, v = uv[:, 0].round().long(), uv[:, 1].round().long()
    inside = (u >= 0) & (u < train.width) & (v >= 0) & (v < train.height)
    target = depth[b][v[inside], u[inside]]
    ok = (target > 0) & ~mask[b][v[inside], u[inside]]
    rel = ((z[inside][ok] - target[ok]).abs() / target[ok])
    assert inside.float().mean() > 0.5
    assert (rel < 0.05).float().mean() > 0.8


def test_ingest_is_deterministic(tiny_scene, tmp_path):
    a = ingest_stage(describe_scene(tiny_scene), IngestConfig(), ArtifactStore(StoreSpec(root=tmp_path / "a")))
    b = ingest_stage(describe_scene(tiny_scene), IngestConfig(), ArtifactStore(StoreSpec(root=tmp_path / "b")))
    assert a.model_dump() == b.model_dump()
