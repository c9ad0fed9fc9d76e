"""Broken scene folders get a SceneError that names the offending file."""

import json
import shutil

import numpy as np
import pytest

from pastel_core.errors import SceneError
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.scenes.dycheck import open_dycheck
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage


@pytest.fixture
def meta_copy(windmill_meta, tmp_path):
    dst = tmp_path / "windmill"
    shutil.copytree(windmill_meta, dst)
    return dst


def _expect(path_part: str, match: str, fn, *args):
    with pytest.raises(SceneError, match=match) as info:
        fn(*args)
    assert str(info.value.path).endswith(path_part), info.value.path
    return info.value


def test_missing_camera_file(meta_copy):
    (meta_copy / "camera" / "0_00042.json").unlink()
    _expect("camera/0_00042.json", "missing", open_dycheck, meta_copy)


def test_malformed_camera_json(meta_copy):
    (meta_copy / "camera" / "1_00003.json").write_text('{"orientation": [[1, 0')
    _expect("camera/1_00003.json", "malformed JSON", open_dycheck, meta_copy)


def test_camera_missing_key_and_bad_rotation(meta_copy):
    path = meta_copy / "camera" / "0_00001.json"
    cam = json.loads(path.read_text())
    del cam["focal_length"]
    path.write_text(json.dumps(cam))
    _expect("camera/0_00001.json", "focal_length", open_dycheck, meta_copy)
    cam["focal_length"] = 700.0
    cam["orientation"] = [[2, 0, 0], [0, 1, 0], [0, 0, 1]]
    path.write_text(json.dumps(cam))
    _expect("camera/0_00001.json", "not a rotation", open_dycheck, meta_copy)


def test_split_disagrees_with_dataset(meta_copy):
    split = json.loads((meta_copy / "splits" / "train.json").read_text())
    for key in split:
        split[key] = split[key][:-1]
    (meta_copy / "splits" / "train.json").write_text(json.dumps(split))
    _expect("splits/train.json", "dataset.json", open_dycheck, meta_copy)


def test_missing_scene_json_and_not_a_scene(meta_copy, tmp_path):
    (meta_copy / "scene.json").unlink()
    _expect("scene.json", "missing", open_dycheck, meta_copy)
    (tmp_path / "empty").mkdir()
    _expect("empty", "not a recognised scene layout", describe_scene, tmp_path / "empty")


def test_ingest_without_images_names_the_first_missing_image(meta_copy, tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    _expect("rgb/2x/0_00000.png", "missing", ingest_stage, describe_scene(meta_copy), IngestConfig(), store)


def test_wrong_image_size(tiny_scene_copy, tmp_path):
    from pastel_core.fileio.images import read_png, write_png

    path = tiny_scene_copy / "rgb" / "2x" / "0_00003.png"
    write_png(path, read_png(path)[:-2])
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    _expect("rgb/2x/0_00003.png", "size", ingest_stage, describe_scene(tiny_scene_copy), IngestConfig(), store)


def test_bad_depth(tiny_scene_copy, tmp_path):
    path = tiny_scene_copy / "depth" / "2x" / "0_00002.npy"
    depth = np.load(path)
    depth[0, 0] = np.nan
    np.save(path, depth)
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    _expect("depth/2x/0_00002.npy", "non-finite", ingest_stage, describe_scene(tiny_scene_copy), IngestConfig(), store)
    depth[0, 0] = -1.0
    np.save(path, depth)
    _expect("depth/2x/0_00002.npy", "negative", ingest_stage, describe_scene(tiny_scene_copy), IngestConfig(), store)


def test_truncated_png(tiny_scene_copy, tmp_path):
    path = tiny_scene_copy / "rgb" / "2x" / "1_00000.png"
    path.write_bytes(path.read_bytes()[:40])
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    _expect("rgb/2x/1_00000.png", "decodable", ingest_stage, describe_scene(tiny_scene_copy), IngestConfig(), store)
