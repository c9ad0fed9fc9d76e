"""The camera exports, read back without pastel: transforms.json by the nerfstudio convention, the COLMAP
model by a parser of COLMAP's binary format written from its documentation (and by pycolmap), each compared
with the tiny scene's own camera files (the Nerfies format DyCheck uses), read here directly."""

import json
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest

from pastel_core.errors import ArtifactError
from pastel_core.scenes.camera_export import export_cameras

FACTOR = 2  # the tiny_ingested fixture's


def _nerfies(scene: Path, item: str) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(cam_from_world [4, 4] in OpenCV axes, K [3, 3] with the principal point from the image's corner,
    (w, h)) at FACTOR, from ``camera/<item>.json``: ``orientation`` is the world-to-camera rotation and
    ``position`` the camera centre; DyCheck casts pixel (i, j)'s ray at (j + 0.5, i + 0.5)."""
    cam = json.loads((scene / "camera" / f"{item}.json").read_text())
    rot, centre = np.array(cam["orientation"]), np.array(cam["position"])
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, -rot @ centre
    f, (px, py) = cam["focal_length"], cam["principal_point"]
    k = np.array([[f / FACTOR, 0, px / FACTOR], [0, f * cam["pixel_aspect_ratio"] / FACTOR, py / FACTOR], [0, 0, 1]])
    w, h = cam["image_size"]
    return pose, k, (w // FACTOR, h // FACTOR)


def _read_cameras_bin(path: Path) -> dict[int, tuple[int, int, int, tuple[float, ...]]]:
    """cameras.bin: uint64 count; per camera int32 id, int32 model, uint64 width, uint64 height, then the
    model's doubles (PINHOLE, model 1: fx, fy, cx, cy)."""
    data, out = path.read_bytes(), {}
    (count,), at = struct.unpack_from("<Q", data), 8
    for _ in range(count):
        cam_id, model, width, height = struct.unpack_from("<iiQQ", data, at)
        at += 24
        assert model == 1, model
        out[cam_id] = (model, width, height, struct.unpack_from("<4d", data, at))
        at += 32
    assert at == len(data)
    return out


def _read_images_bin(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray, int]]:
    """images.bin: uint64 count; per image int32 id, qw qx qy qz tx ty tz (doubles: cam_from_world), int32
    camera id, a NUL-terminated name, uint64 point count, then (x, y, int64 point id) per point."""
    data, out = path.read_bytes(), {}
    (count,), at = struct.unpack_from("<Q", data), 8
    for _ in range(count):
        _, qw, qx, qy, qz, tx, ty, tz, cam_id = struct.unpack_from("<i7di", data, at)
        at += 4 + 56 + 4
        end = data.index(b"\0", at)
        name, at = data[at:end].decode(), end + 1
        (points,) = struct.unpack_from("<Q", data, at)
        at += 8 + points * 24
        out[name] = (np.array([qw, qx, qy, qz]), np.array([tx, ty, tz]), cam_id)
    assert at == len(data)
    return out


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def exported(tiny_ingested, tiny_scene, tmp_path_factory):
    scene, store = tiny_ingested
    out = tmp_path_factory.mktemp("exports")
    return export_cameras(scene, store, out), out, scene


def test_transforms_json_holds_the_datasets_cameras_and_frames(exported, tiny_scene):
    written, out, scene = exported
    doc = json.loads((out / written.transforms).read_text())
    frames = {f["file_path"]: f for f in doc["frames"]}
    assert len(frames) == written.num_frames == sum(s.num_frames for s in scene.splits.values())
    assert doc["train_filenames"] == [f"images/train/{i}.png" for i in scene.splits["train"].item_ids]
    assert doc["val_filenames"] == [f"images/val/{i}.png" for i in scene.splits["val"].item_ids]
    gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])
    for split in ("train", "val"):
        for index, item in enumerate(scene.splits[split].item_ids):
            frame = frames[f"images/{split}/{item}.png"]
            pose, k, (w, h) = _nerfies(tiny_scene, item)
            # nerfstudio: camera-to-world, OpenGL axes; back to OpenCV's cam_from_world
            np.testing.assert_allclose(np.linalg.inv(np.array(frame["transform_matrix"]) @ gl_from_cv), pose,
                                       atol=1e-9)
            assert (frame["w"], frame["h"]) == (w, h)
            np.testing.assert_allclose([frame["fl_x"], frame["fl_y"], frame["cx"], frame["cy"]],
                                       [k[0, 0], k[1, 1], k[0, 2], k[1, 2]], rtol=1e-12)
            assert frame["split"] == split and frame["frame_index"] == index
            image = cv2.imread(str(out / frame["file_path"]), cv2.IMREAD_UNCHANGED)
            source = cv2.imread(str(tiny_scene / "rgb" / f"{FACTOR}x" / f"{item}.png"), cv2.IMREAD_UNCHANGED)
            np.testing.assert_array_equal(image, source[..., :3])


def test_the_colmap_model_holds_the_same_cameras(exported, tiny_scene):
    import pycolmap

    written, out, scene = exported
    folder = out / written.colmap
    cameras, images = _read_cameras_bin(folder / "cameras.bin"), _read_images_bin(folder / "images.bin")
    assert len(images) == written.num_frames
    for split in ("train", "val"):
        for item in scene.splits[split].item_ids:
            q, t, cam_id = images[f"{split}/{item}.png"]
            pose, k, (w, h) = _nerfies(tiny_scene, item)
            np.testing.assert_allclose(_rotation(q), pose[:3, :3], atol=1e-9)
            np.testing.assert_allclose(t, pose[:3, 3], atol=1e-9)
            _, width, height, params = cameras[cam_id]
            assert (width, height) == (w, h)
            np.testing.assert_allclose(params, [k[0, 0], k[1, 1], k[0, 2], k[1, 2]], rtol=1e-12)
            assert (out / "images" / split / f"{item}.png").is_file()  # COLMAP's image folder: images/
    rec = pycolmap.Reconstruction(str(folder))  # and COLMAP's own reader agrees
    assert rec.num_reg_images() == len(images)


def test_a_second_export_replaces_the_first_whole(exported, tiny_ingested):
    written, out, _ = exported
    scene, store = tiny_ingested
    stale = out / "images" / "train" / "stale.png"
    stale.write_bytes(b"not an export")
    again = export_cameras(scene, store, out)
    assert again == written and not stale.exists()
    assert not list(out.glob(".export-*")) and not list(out.rglob(".*.old-*"))


def test_a_scene_without_cameras_is_refused_before_anything_is_written(tiny_ingested, tmp_path):
    scene, store = tiny_ingested
    bare = scene.model_copy(update={"splits": {name: s.model_copy(update={"cam_from_world": None})
                                               for name, s in scene.splits.items()}})
    with pytest.raises(ArtifactError, match="no split has cameras yet"):
        export_cameras(bare, store, tmp_path / "exports")
    assert not (tmp_path / "exports").exists()
