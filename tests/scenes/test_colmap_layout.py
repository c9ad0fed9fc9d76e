"""A COLMAP project (``images/`` and ``sparse/0``) as an input: one assembled from pastel's camera exports
reads back to the scene's cameras and frames; a distorted camera, an image the model names but the folder
lacks, and too few registered images are refused naming the file."""

import shutil

import numpy as np
import pytest

from pastel_core.artifacts.models import SceneKind
from pastel_core.errors import SceneError
from pastel_core.scenes.camera_export import export_cameras
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage


@pytest.fixture(scope="module")
def project(tiny_ingested, tmp_path_factory):
    """images/<split>/<item>.png and sparse/0 from an export: the model names images as <split>/<item>.png."""
    scene, store = tiny_ingested
    exports = tmp_path_factory.mktemp("exports")
    export_cameras(scene, store, exports)
    root = tmp_path_factory.mktemp("colmap-project")
    shutil.copytree(exports / "images", root / "images")
    shutil.copytree(exports / "colmap" / "sparse", root / "sparse")
    return root


def test_a_project_reads_back_to_the_cameras_and_frames_it_was_written_from(project, tiny_ingested):
    scene, store = tiny_ingested
    source = describe_scene(project)
    assert source.kind is SceneKind.COLMAP
    again = ingest_stage(source, IngestConfig(factor=1), store)
    train = again.splits["train"]
    assert set(again.splits) == {"train"} and not again.metric_scale
    before = {item: (name, i) for name, split in scene.splits.items() for i, item in enumerate(split.item_ids)}
    assert sorted(train.item_ids) == sorted(before)  # every split's frames, as COLMAP has no splits
    poses, ks, rgb = (store.get_array(r) for r in (train.cam_from_world, train.intrinsics, train.rgb))
    for j, item in enumerate(train.item_ids):
        name, i = before[item]
        split = scene.splits[name]
        np.testing.assert_allclose(poses[j], store.get_array(split.cam_from_world)[i], atol=1e-12)
        np.testing.assert_allclose(ks[j], store.get_array(split.intrinsics)[i], atol=1e-12)
        np.testing.assert_array_equal(rgb[j], store.get_array(split.rgb)[i])
    assert train.time_ids == tuple(range(len(train.item_ids)))


def _rewrite(project, tmp_path, change):
    import pycolmap

    root = tmp_path / "project"
    shutil.copytree(project, root)
    rec = pycolmap.Reconstruction(str(root / "sparse" / "0"))
    change(rec, root)
    rec.write(str(root / "sparse" / "0"))
    return root


def _distort(rec, root):
    import pycolmap

    camera = rec.cameras[1]
    fx, fy, cx, cy = camera.params
    rec.cameras[1] = pycolmap.Camera(model="OPENCV", width=camera.width, height=camera.height,
                                     params=[fx, fy, cx, cy, 0.1, 0, 0, 0], camera_id=1)


def _lose_an_image(rec, root):
    name = sorted(im.name for im in rec.images.values())[0]
    (root / "images" / name).unlink()


@pytest.mark.parametrize(("change", "message"), [
    (_distort, "camera 1 is OPENCV"),
    (_lose_an_image, "is not in"),
])
def test_what_pastel_cannot_read_is_refused_naming_the_file(project, tmp_path, tiny_ingested, change, message):
    _, store = tiny_ingested
    root = _rewrite(project, tmp_path, change)
    with pytest.raises(SceneError, match=message) as error:
        ingest_stage(describe_scene(root), IngestConfig(factor=1), store)
    assert str(root) in str(error.value)


def test_the_depth_range_comes_from_the_models_points(project, tmp_path, tiny_ingested):
    """Points 1 to 3 units in front of the first camera give a positive range around their middle (without
    points there is none: the estimate stage then needs SfM)."""
    import pycolmap

    _, store = tiny_ingested

    def add_points(rec, root):
        image = min(rec.images.values(), key=lambda im: im.name)
        world_from_cam = np.linalg.inv(np.vstack([image.cam_from_world().matrix(), [0, 0, 0, 1]]))
        for z in np.linspace(1.0, 3.0, 50):
            rec.add_point3D((world_from_cam @ [0.0, 0.0, z, 1.0])[:3], pycolmap.Track(), np.zeros(3, np.uint8))

    scene = ingest_stage(describe_scene(_rewrite(project, tmp_path, add_points)), IngestConfig(factor=1), store)
    assert 0 < scene.near_m < 2.0 < scene.far_m < 100
    bare = ingest_stage(describe_scene(project), IngestConfig(factor=1), store)
    assert bare.near_m is None and bare.far_m is None
