"""A scene's cameras in the formats other tools read: ``OUT/exports/`` after the estimate stage.

- ``images/<split>/<item id>.png``: the frames at the scene's factor, which the intrinsics refer to;
- ``transforms.json``: the nerfstudio / instant-ngp convention. Per frame, ``transform_matrix`` is the
  camera-to-world matrix in OpenGL axes (x right, y up, z backwards), ``file_path`` the frame's image
  relative to the folder, and its own intrinsics ``fl_x, fl_y, cx, cy, w, h`` with the principal point
  measured from the image's top-left corner (pastel's is from the top-left pixel's centre: + 0.5).
  ``train_filenames`` and ``val_filenames`` list the splits (nerfstudio reads them); every frame also
  carries ``split``, ``time_id`` and ``frame_index`` (its index in the split); ``metric_scale``, ``fps``
  and, when the scene has them, ``near`` and ``far`` (the depth range, in the poses' units) are pastel's
  (other readers ignore them; pastel's ``transforms`` loader reads them back).
- ``colmap/sparse/0``: a COLMAP model written by pycolmap (binary): one ``PINHOLE`` camera per distinct
  image size and intrinsics, one image per frame named ``<split>/<item id>.png`` (the image folder is
  ``images/``), ``cam_from_world`` in OpenCV axes as pastel's, no 3D points.

Poses are in pastel's world: metres, or the scene's units when ``metric_scale`` is false. The frames the
holdout protocol keeps out of training are input frames like the others and are exported with them, in
``train``.
"""

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneArtifact, SplitArtifact
from pastel_core.errors import ArtifactError
from pastel_core.evaluate.holdout import HOLDOUT, rejoin_holdout
from pastel_core.fileio.atomic import atomic_write_text
from pastel_core.fileio.images import write_png
from pastel_core.fileio.store import ArtifactStore

#: OpenCV camera axes (x right, y down, z forward) to OpenGL's (x right, y up, z backwards), either way.
_FLIP_YZ = np.diag([1.0, -1.0, -1.0, 1.0])


class CameraExports(BaseModel):
    """What ``export_cameras`` wrote, relative to its folder."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    transforms: str = Field(description="transforms.json (nerfstudio / instant-ngp).")
    colmap: str = Field(description="The COLMAP model folder (cameras.bin, images.bin, ...).")
    images: str = Field(description="The frames' PNG folder.")
    num_frames: int = Field(ge=1, description="Frames exported, over every split with cameras.")
    metric_scale: bool = Field(description="False when the poses are in the scene's arbitrary units.")


_Cameras = list[tuple[str, SplitArtifact, np.ndarray, np.ndarray]]


def _corner_pinhole(k: np.ndarray) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) with the principal point from the image's corner, as nerfstudio and COLMAP measure
    it (pastel's is from the top-left pixel's centre)."""
    return float(k[0, 0]), float(k[1, 1]), float(k[0, 2] + 0.5), float(k[1, 2] + 0.5)


def _split_cameras(scene: SceneArtifact, store: ArtifactStore) -> _Cameras:
    """(split name, split, cam_from_world [N, 4, 4], K [N, 3, 3]) of every split that has cameras."""
    out = []
    # train first, then the others by name: the same files whatever order the manifest lists them in (a
    # manifest read back from JSON has its keys sorted). Held-out frames are input frames, with cameras as
    # theirs; the images are written from their own split.
    splits = {"train": rejoin_holdout(scene, store, keys=("cam_from_world", "intrinsics"))}
    splits |= {name: scene.splits[name] for name in sorted(scene.splits) if name not in (HOLDOUT, "train")}
    for name, split in splits.items():
        if split.cam_from_world is None or split.intrinsics is None:
            continue
        poses, ks = store.get_array(split.cam_from_world), store.get_array(split.intrinsics)
        if poses.shape != (split.num_frames, 4, 4) or ks.shape != (split.num_frames, 3, 3):
            raise ArtifactError(store.path_of(split.cam_from_world),
                                f"split {name}: cameras of shapes {poses.shape} and {ks.shape}, expected "
                                f"({split.num_frames}, 4, 4) and ({split.num_frames}, 3, 3)")
        skew = np.abs(ks[:, 0, 1]).max(initial=0.0)
        if skew > 1e-9 * np.abs(ks[:, 0, 0]).max(initial=1.0):
            raise ArtifactError(store.path_of(split.intrinsics),
                                f"split {name}: intrinsics with skew {skew:g}; neither transforms.json nor a "
                                "PINHOLE camera can hold it")
        out.append((name, split, poses.astype(np.float64), ks.astype(np.float64)))
    if not out:
        raise ArtifactError(scene.source.root, "no split has cameras yet: export them after the estimate stage")
    return out


def _transforms(splits: _Cameras, extras: dict) -> dict:
    frames, names = [], {}
    for name, split, poses, ks in splits:
        for i, item in enumerate(split.item_ids):
            path = f"images/{name}/{item}.png"
            names.setdefault(name, []).append(path)
            fx, fy, cx, cy = _corner_pinhole(ks[i])
            frames.append({
                "file_path": path, "transform_matrix": (np.linalg.inv(poses[i]) @ _FLIP_YZ).tolist(),
                "fl_x": fx, "fl_y": fy, "cx": cx, "cy": cy, "w": split.width, "h": split.height,
                "split": name, "time_id": split.time_ids[i], "frame_index": i})
    out = {"camera_model": "OPENCV", "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, **extras, "frames": frames}
    for name in ("train", "val"):
        if name in names:
            out[f"{name}_filenames"] = names[name]
    return out


def _write_colmap(splits: _Cameras, folder: Path) -> None:
    """The COLMAP model into ``folder`` (created): a rig and a frame per image, as COLMAP 3.12+ models
    are."""
    import pycolmap

    rec = pycolmap.Reconstruction()
    cameras: dict[tuple, int] = {}
    image_id = 0
    for name, split, poses, ks in splits:
        for i, item in enumerate(split.item_ids):
            params = _corner_pinhole(ks[i])
            key = (split.width, split.height, *params)
            if key not in cameras:
                camera_id = cameras[key] = len(cameras) + 1
                rec.add_camera(pycolmap.Camera(model="PINHOLE", width=split.width, height=split.height,
                                               params=list(params), camera_id=camera_id))
                rig = pycolmap.Rig(rig_id=camera_id)
                rig.add_ref_sensor(rec.cameras[camera_id].sensor_id)
                rec.add_rig(rig)
            camera_id = cameras[key]
            image_id += 1
            frame = pycolmap.Frame(frame_id=image_id, rig_id=camera_id)
            frame.rig_from_world = pycolmap.Rigid3d(pycolmap.Rotation3d(poses[i, :3, :3]), poses[i, :3, 3])
            image = pycolmap.Image(name=f"{name}/{item}.png", camera_id=camera_id, image_id=image_id,
                                   frame_id=image_id)
            frame.add_data_id(image.data_id)
            rec.add_frame(frame)
            rec.add_image(image)
    folder.mkdir(parents=True)
    rec.write(str(folder))


def _replace_dir(tmp: Path, dest: Path) -> None:
    """``tmp`` becomes ``dest`` (an older ``dest`` is removed first)."""
    if dest.exists():
        old = dest.with_name(f".{dest.name}.old-{os.getpid()}")
        dest.rename(old)
        tmp.rename(dest)
        shutil.rmtree(old)
    else:
        tmp.rename(dest)


def export_cameras(scene: SceneArtifact, store: ArtifactStore, out_dir: Path) -> CameraExports:
    """``out_dir/images/``, ``out_dir/transforms.json`` and ``out_dir/colmap/sparse/0`` from every split of
    ``scene`` that has cameras (the estimate stage's output). Each is written whole or not at all.

    Raises:
        ArtifactError: when no split has cameras, or a split's cameras have the wrong shape or a skew.
    """
    out_dir = Path(out_dir)
    splits = _split_cameras(scene, store)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".export-") as tmp:
        tmp = Path(tmp)
        exported = {name for name, _, _, _ in splits}
        for name, split in scene.splits.items():
            folder = "train" if name == HOLDOUT else name
            if folder not in exported:
                continue
            if split.rgb is None:
                raise ArtifactError(scene.source.root, f"split {name} has cameras but no frames")
            frames = store.get_array(split.rgb, mmap=True)
            for i, item in enumerate(split.item_ids):
                write_png(tmp / "images" / folder / f"{item}.png", np.asarray(frames[i]))
        _write_colmap(splits, tmp / "colmap" / "sparse" / "0")
        _replace_dir(tmp / "images", out_dir / "images")
        (out_dir / "colmap" / "sparse").mkdir(parents=True, exist_ok=True)
        _replace_dir(tmp / "colmap" / "sparse" / "0", out_dir / "colmap" / "sparse" / "0")
    extras = {"metric_scale": scene.metric_scale, "fps": scene.fps}
    extras |= {k: v for k, v in (("near", scene.near_m), ("far", scene.far_m)) if v is not None}
    transforms = _transforms(splits, extras)
    atomic_write_text(out_dir / "transforms.json", json.dumps(transforms, indent=2) + "\n")
    return CameraExports(transforms="transforms.json", colmap="colmap/sparse/0", images="images",
                         num_frames=sum(s.num_frames for _, s, _, _ in splits), metric_scale=scene.metric_scale)
