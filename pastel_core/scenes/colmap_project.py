"""A COLMAP project (``images/`` beside the model ``sparse/0/`` or ``sparse/``) in pastel's conventions.

The model is read by pycolmap (binary or text). Every registered image is a training frame, in the order
of the image names, with time = that order; images the model did not register are left out. Cameras must
be pinhole (``SIMPLE_PINHOLE``, ``PINHOLE``, or a distortion model whose coefficients are all 0): COLMAP's
``image_undistorter`` turns any other into one. COLMAP's principal point is measured from the image's
corner, pastel's from the top-left pixel's centre (- 0.5). The scale is COLMAP's (``metric_scale`` false)
and depth is left to the estimate stage, whose plane sweep searches the depth range the model's 3D points
span in each camera.
"""

from pathlib import Path

import numpy as np

from pastel_core.artifacts.models import SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio.images import read_scene_rgb
from pastel_core.fileio.resample import resize_rgb
from pastel_core.geometry.camera import scaled_image_size
from pastel_core.geometry.convert import intrinsics_from_colmap
from pastel_core.scenes.frames import DEFAULT_FPS, LoadedScene, LoadedSplit

_MODEL_FILES = ("cameras.bin", "cameras.txt")


def model_dir(root: Path) -> Path | None:
    """``root/sparse/0`` or ``root/sparse`` when it holds a model, else None."""
    for folder in (Path(root) / "sparse" / "0", Path(root) / "sparse"):
        if any((folder / name).is_file() for name in _MODEL_FILES):
            return folder
    return None


def is_colmap_project(root: Path) -> bool:
    return (Path(root) / "images").is_dir() and model_dir(root) is not None


def _pinhole(camera, where: Path) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of a COLMAP camera, corner origin."""
    name, params = camera.model.name, [float(p) for p in camera.params]
    if name == "SIMPLE_PINHOLE" or (name in ("SIMPLE_RADIAL", "RADIAL") and not any(params[3:])):
        return params[0], params[0], params[1], params[2]
    if name == "PINHOLE" or (name in ("OPENCV", "FULL_OPENCV") and not any(params[4:])):
        return params[0], params[1], params[2], params[3]
    raise SceneError(where, f"camera {camera.camera_id} is {name} {params}: pastel takes pinhole cameras "
                            "(undistort the project first: colmap image_undistorter)")


def load_colmap_project(source: SceneSource, factor: int) -> LoadedScene:
    import pycolmap

    root = Path(source.root)
    folder = model_dir(root)
    try:
        rec = pycolmap.Reconstruction(str(folder))
    except Exception as exc:  # noqa: BLE001  (pycolmap raises its own types for every malformed file)
        raise SceneError(folder, f"pycolmap cannot read this model: {exc}") from None
    images = sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: im.name)
    if len(images) < 2:
        raise SceneError(folder, f"{len(images)} registered image(s); need at least 2")
    sizes = {(rec.cameras[im.camera_id].width, rec.cameras[im.camera_id].height) for im in images}
    if len(sizes) != 1:
        raise SceneError(folder, f"images of several sizes {sorted(sizes)}; pastel needs one")
    ((w, h),) = sizes
    width, height = scaled_image_size(w, h, factor)
    sx, sy = width / w, height / h
    poses, ks, files = [], [], []
    for im in images:
        fx, fy, cx, cy = _pinhole(rec.cameras[im.camera_id], folder)
        ks.append(intrinsics_from_colmap(fx * sx, fy * sy, cx * sx, cy * sy).numpy())  # corner values scale
        poses.append(np.vstack([im.cam_from_world().matrix(), [0.0, 0.0, 0.0, 1.0]]))
        path = root / "images" / im.name
        if not path.is_file():
            raise SceneError(path, f"the model's image {im.name!r} is not in {root / 'images'}")
        files.append(path)
    items = tuple(p.stem for p in files)
    if len(set(items)) != len(items):
        raise SceneError(folder, "two images share a file stem; item ids must be unique")

    def rgb(i):
        return resize_rgb(read_scene_rgb(files[i], (w, h)), (width, height))

    near, far = _depth_range(rec, poses)
    train = LoadedSplit(name="train", item_ids=items, time_ids=tuple(range(len(items))),
                        camera_ids=(0,) * len(items), width=width, height=height, cam_from_world=np.stack(poses),
                        intrinsics=np.stack(ks), rgb=rgb, depth_unit="scene units")
    return LoadedScene(source=source, factor=factor, fps=DEFAULT_FPS, world_up=None, near_m=near, far_m=far,
                       splits={"train": train}, metric_scale=False)


def _depth_range(rec, poses: list[np.ndarray]) -> tuple[float | None, float | None]:
    """The 1st and 99th percentiles of the model's points' depths over the cameras (None without points)."""
    if not rec.points3D:
        return None, None
    points = np.array([p.xyz for p in rec.points3D.values()])
    z = np.concatenate([(pose[:3, :3] @ points.T + pose[:3, 3:])[2] for pose in poses])
    z = z[z > 0]
    if z.size < 2:
        return None, None
    return float(np.percentile(z, 1)), float(np.percentile(z, 99))
