"""The nerfstudio / instant-ngp layout (``transforms.json``): pastel's own camera exports ingest back to the
same cameras and frames, a hand-written Blender-style file reads by its own conventions, and what pastel
cannot model is refused naming the file."""

import json

import numpy as np
import pytest

from pastel_core.artifacts.models import SceneKind
from pastel_core.errors import SceneError
from pastel_core.fileio.images import write_png
from pastel_core.scenes.camera_export import export_cameras
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage


@pytest.fixture(scope="module")
def round_trip(tiny_ingested, tmp_path_factory):
    scene, store = tiny_ingested
    exports = tmp_path_factory.mktemp("exports")
    export_cameras(scene, store, exports)
    source = describe_scene(exports)
    return scene, store, source, ingest_stage(source, IngestConfig(factor=1), store)


def test_an_export_ingests_back_to_the_same_cameras_and_frames(round_trip):
    scene, store, source, again = round_trip
    assert source.kind is SceneKind.TRANSFORMS
    assert set(again.splits) == {"train", "val"} and again.metric_scale == scene.metric_scale
    assert again.fps == scene.fps and (again.near_m, again.far_m) == (scene.near_m, scene.far_m)
    for name, split in again.splits.items():
        before = scene.splits[name]
        assert split.item_ids == before.item_ids and split.time_ids == before.time_ids
        assert (split.width, split.height) == (before.width, before.height)
        np.testing.assert_allclose(store.get_array(split.cam_from_world), store.get_array(before.cam_from_world),
                                   atol=1e-12)
        np.testing.assert_allclose(store.get_array(split.intrinsics), store.get_array(before.intrinsics),
                                   atol=1e-12)
        np.testing.assert_array_equal(store.get_array(split.rgb), store.get_array(before.rgb))
        assert split.depth_m is None  # left to the estimate stage


def _blender_scene(root, **extra):
    """Two 8x6 frames named without an extension, the field of view as camera_angle_x (NeRF's synthetic
    scenes): the focal is W / 2 / tan(angle / 2), the principal point the image centre."""
    root.mkdir()
    frames = []
    for i in range(2):
        write_png(root / f"r_{i}.png", np.full((6, 8, 3), 40 * i, np.uint8))
        c2w = np.eye(4)
        c2w[:3, 3] = (0.0, 0.0, 2.0 + i)  # looking along -z at the origin, OpenGL axes
        frames.append({"file_path": f"./r_{i}", "transform_matrix": c2w.tolist()})
    (root / "transforms.json").write_text(json.dumps({"camera_angle_x": 2 * np.arctan(0.5), "frames": frames,
                                                      **extra}))
    return root


def test_a_blender_style_file_reads_by_its_conventions(tmp_path, tiny_ingested):
    _, store = tiny_ingested
    scene = ingest_stage(describe_scene(_blender_scene(tmp_path / "blender")), IngestConfig(factor=1), store)
    train = scene.splits["train"]
    k, poses = store.get_array(train.intrinsics), store.get_array(train.cam_from_world)
    np.testing.assert_allclose(k[0], [[8.0, 0, 3.5], [0, 8.0, 2.5], [0, 0, 1]])  # centre: (W - 1) / 2
    # OpenCV axes: the camera at z = 2 looks along -z, so world point (0, 0, 0) is 2 in front of it
    np.testing.assert_allclose(poses[0] @ [0, 0, 0, 1], [0, 0, 2, 1], atol=1e-12)
    assert train.item_ids == ("r_0", "r_1") and train.time_ids == (0, 1) and not scene.metric_scale


@pytest.mark.parametrize(("extra", "message"), [
    ({"k1": 0.1}, "lens distortion {'k1': 0.1}"),
    ({"camera_model": "OPENCV_FISHEYE"}, "camera_model 'OPENCV_FISHEYE'"),
    ({"train_filenames": ["./r_7"]}, "train_filenames names ['./r_7']"),
])
def test_what_pastel_cannot_model_is_refused_naming_the_file(tmp_path, tiny_ingested, extra, message):
    _, store = tiny_ingested
    root = _blender_scene(tmp_path / "bad", **extra)
    with pytest.raises(SceneError, match="transforms.json") as error:
        ingest_stage(describe_scene(root), IngestConfig(factor=1), store)
    assert message in str(error.value)
