"""A nerfstudio / instant-ngp folder (``transforms.json`` beside its images) in pastel's conventions.

The cameras are the file's: per frame ``transform_matrix`` (camera to world, OpenGL axes) and the
intrinsics ``fl_x, fl_y, cx, cy, w, h`` (per frame, else at the top level; ``camera_angle_x`` also works),
with the principal point from the image's corner. Pinhole cameras only: a distortion coefficient other than
0, or a fisheye or equirectangular ``camera_model``, is refused. ``train_filenames`` / ``val_filenames``
give the splits when present (else every frame trains), in their listed order; ``time_id`` per frame gives
its time (else its index in ``frames``). Images are used at their size divided by the ingest factor.

The scale is unknown unless the file says ``"metric_scale": true`` (pastel's own exports do), ``fps``
defaults to 30, and ``near`` / ``far`` (the depth range the estimate stage's plane sweep searches; without
them it needs SfM's points) are read when present. Depth is left to the estimate stage. pastel's exports
(``OUT/exports/``) read back through this loader.
"""

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from pastel_core.artifacts.models import SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio.images import read_scene_rgb
from pastel_core.fileio.resample import resize_rgb
from pastel_core.geometry.camera import scaled_image_size
from pastel_core.geometry.convert import cam_from_world_from_opengl, intrinsics_from_nerf_transforms
from pastel_core.scenes.frames import DEFAULT_FPS, LoadedScene, LoadedSplit

TRANSFORMS = "transforms.json"
_PINHOLE_MODELS = ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")
_DISTORTION = ("k1", "k2", "k3", "k4", "p1", "p2")
_INTRINSICS = ("fl_x", "fl_y", "cx", "cy", "w", "h", "camera_angle_x")


def is_transforms_scene(root: Path) -> bool:
    return (Path(root) / TRANSFORMS).is_file()


def _read(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SceneError(path, f"not a readable JSON file: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list) or not doc["frames"]:
        raise SceneError(path, "expected an object with a non-empty 'frames' list")
    model = doc.get("camera_model", "OPENCV")
    if model not in _PINHOLE_MODELS:
        raise SceneError(path, f"camera_model {model!r}: pastel takes pinhole cameras ({', '.join(_PINHOLE_MODELS)})")
    return doc


def _image_path(root: Path, file_path: str) -> Path:
    path = root / file_path
    if not path.suffix and not path.exists():  # Blender's synthetic scenes name frames without ".png"
        path = path.with_suffix(".png")
    return path


class _Frame(NamedTuple):
    """One frame of the file, in pastel's conventions at the ingest factor."""

    pose: np.ndarray  # cam_from_world [4, 4]
    k: np.ndarray  # [3, 3]
    size: tuple[int, int]  # (w, h)
    image: Path
    source_size: tuple[int, int]  # the image's own (w, h)
    time: int


def _frame(path: Path, doc: dict, frame: dict, index: int, root: Path, factor: int) -> _Frame:
    where = f"{path} (frame {index})"
    if not isinstance(frame, dict) or "file_path" not in frame or "transform_matrix" not in frame:
        raise SceneError(where, "a frame needs 'file_path' and 'transform_matrix'")
    get = {k: frame.get(k, doc.get(k)) for k in _INTRINSICS + _DISTORTION}
    bent = {k: get[k] for k in _DISTORTION if get[k]}
    if bent:
        raise SceneError(where, f"lens distortion {bent}: pastel takes pinhole cameras (undistort the images "
                                "first, e.g. with COLMAP's image_undistorter)")
    image = _image_path(root, str(frame["file_path"]))
    if get["w"] is None or get["h"] is None:
        first = read_scene_rgb(image)
        get["w"], get["h"] = first.shape[1], first.shape[0]
    w, h = int(get["w"]), int(get["h"])
    width, height = scaled_image_size(w, h, factor)
    sx, sy = width / w, height / h
    try:
        pose = cam_from_world_from_opengl(torch.tensor(frame["transform_matrix"], dtype=torch.float64)).numpy()
        scaled = {k: None if get[k] is None else float(get[k]) * s
                  for k, s in (("fl_x", sx), ("fl_y", sy), ("cx", sx), ("cy", sy))}
        k = intrinsics_from_nerf_transforms(width, height, get["camera_angle_x"], **scaled).numpy()
        time = int(frame.get("time_id", index))
    except (ValueError, TypeError, RuntimeError) as exc:
        raise SceneError(where, f"camera not readable: {exc}") from None
    return _Frame(pose, k, (width, height), image, (w, h), time)


def _split(name: str, frames: list[_Frame], path: Path, unit: str) -> LoadedSplit:
    """The split of ``frames``, as listed: frames of several cameras may share a time."""
    sizes = {f.size for f in frames}
    if len(sizes) != 1:
        raise SceneError(path, f"split {name}: frames of several sizes {sorted(sizes)}; pastel needs one")
    ((width, height),) = sizes
    items = tuple(f.image.stem for f in frames)
    if len(set(items)) != len(items):
        raise SceneError(path, f"split {name}: two frames share an image name; item ids must be unique")

    def rgb(i):
        return resize_rgb(read_scene_rgb(frames[i].image, frames[i].source_size), (width, height))

    return LoadedSplit(name=name, item_ids=items, time_ids=tuple(f.time for f in frames),
                       camera_ids=(0,) * len(frames), width=width, height=height,
                       cam_from_world=np.stack([f.pose for f in frames]), intrinsics=np.stack([f.k for f in frames]),
                       rgb=rgb, depth_unit=unit)


def load_transforms(source: SceneSource, factor: int) -> LoadedScene:
    root = Path(source.root)
    path = root / TRANSFORMS
    doc = _read(path)
    frames = doc["frames"]
    parsed = [_frame(path, doc, f, i, root, factor) for i, f in enumerate(frames)]
    by_path = {str(f["file_path"]): i for i, f in enumerate(frames)}
    lists = {name: doc.get(f"{name}_filenames") for name in ("train", "val")}
    if lists["train"] is None:
        lists = {"train": list(by_path)}
    metric = doc.get("metric_scale") is True
    splits = {}
    for name, names in lists.items():
        if names is None:
            continue
        unknown = [n for n in names if n not in by_path]
        if unknown:
            raise SceneError(path, f"{name}_filenames names {unknown[:3]}, which no frame has")
        chosen = [by_path[n] for n in names]
        splits[name] = _split(name, [parsed[i] for i in chosen], path, "metres" if metric else "scene units")
    near, far = (float(doc[k]) if isinstance(doc.get(k), int | float) else None for k in ("near", "far"))
    return LoadedScene(source=source, factor=factor, fps=float(doc.get("fps", DEFAULT_FPS)), world_up=None,
                       near_m=near, far_m=far, splits=splits, metric_scale=metric)
