"""Kubric-4D scenes in the layout of the Generative Camera Dolly release
(basilevh/gcd ``data-gen/export_kub_mv.py``)::

    scn{idx:05d}/scn{idx:05d}_p0_v{V}.json          metadata per view V (written last by the exporter)
    scn{idx:05d}/frames_p0_v{V}/rgba_{t:05d}.png    uint8 RGBA
    scn{idx:05d}/frames_p0_v{V}/depth_{t:05d}.tiff  float32 "ball" depth: distance to the camera centre, metres
    scn{idx:05d}/frames_p0_v{V}/segmentation_{t:05d}.png  instance ids, 0 = background

The per-view JSON holds ``scene.resolution`` (W, H), ``scene.num_frames``,
optionally ``scene.frame_rate``, ``camera.K`` (3x3, normalised by W and H,
with Blender's sign flips), per frame ``camera.quaternions`` (w, x, y, z,
Blender camera-to-world) and ``camera.positions``, and ``instances``: one
entry per object, in segmentation order (instance ``k`` has segmentation id
``k + 1``), with its world pose per frame (``positions``, ``quaternions``
w, x, y, z), as Kubric's ``get_instance_info`` writes them.
"""

import re
from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.errors import ArtifactError, SceneError
from pastel_core.fileio.atomic import atomic_write_bytes
from pastel_core.fileio.dycheck import read_model
from pastel_core.fileio.images import read_scene_channel, read_scene_rgb

_VIEW_JSON = re.compile(r"^(scn\d+)_p0_v(\d+)\.json$")


class KubricSceneMeta(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)
    resolution: tuple[int, int] = Field(description="(W, H) in pixels.")
    num_frames: int = Field(gt=0)
    frame_rate: float = Field(24.0, gt=0)


class KubricCameraMeta(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)
    K: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    quaternions: list[tuple[float, float, float, float]] = Field(description="(w, x, y, z) per frame.")
    positions: list[tuple[float, float, float]]


class KubricInstanceMeta(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)
    positions: list[tuple[float, float, float]] = Field(description="World position per frame.")
    quaternions: list[tuple[float, float, float, float]] = Field(description="World rotation (w, x, y, z) per frame.")


class KubricViewMeta(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)
    scene: KubricSceneMeta
    camera: KubricCameraMeta
    instances: list[KubricInstanceMeta] | None = Field(None, description="Objects in segmentation order "
                                                                         "(None: not recorded).")


def view_json_path(root: Path, view: int) -> Path:
    return Path(root) / f"{Path(root).name}_p0_v{view}.json"


def frames_dir(root: Path, view: int) -> Path:
    return Path(root) / f"frames_p0_v{view}"


def rgba_path(root: Path, view: int, t: int) -> Path:
    return frames_dir(root, view) / f"rgba_{t:05d}.png"


def depth_path(root: Path, view: int, t: int) -> Path:
    return frames_dir(root, view) / f"depth_{t:05d}.tiff"


def segmentation_path(root: Path, view: int, t: int) -> Path:
    return frames_dir(root, view) / f"segmentation_{t:05d}.png"


def is_kubric_scene(root: Path) -> bool:
    root = Path(root)
    return root.is_dir() and any(_VIEW_JSON.match(p.name) for p in root.glob("*_p0_v*.json"))


def view_ids(root: Path) -> list[int]:
    """Views whose metadata JSON exists (the exporter writes it last: a view without one is incomplete)."""
    return sorted(int(m.group(2)) for p in Path(root).glob("*_p0_v*.json") if (m := _VIEW_JSON.match(p.name)))


def read_view_meta(root: Path, view: int) -> KubricViewMeta:
    path = view_json_path(root, view)
    meta = read_model(path, KubricViewMeta)
    n = meta.scene.num_frames
    if len(meta.camera.quaternions) != n or len(meta.camera.positions) != n:
        raise SceneError(path, f"num_frames {n} but {len(meta.camera.quaternions)} quaternions and "
                               f"{len(meta.camera.positions)} positions")
    for k, instance in enumerate(meta.instances or []):
        if len(instance.quaternions) != n or len(instance.positions) != n:
            raise SceneError(path, f"num_frames {n} but instance {k} has {len(instance.quaternions)} quaternions "
                                   f"and {len(instance.positions)} positions")
    return meta


def frame_times(root: Path, view: int) -> list[int]:
    """Times t of the ``rgba_{t}.png`` frames present for a view, sorted."""
    return sorted(int(p.stem.split("_")[-1]) for p in frames_dir(root, view).glob("rgba_*.png"))


def _check(path: Path, image: np.ndarray, wh: tuple[int, int]) -> None:
    if (image.shape[1], image.shape[0]) != tuple(wh):
        raise SceneError(path, f"size {image.shape[1]}x{image.shape[0]} (WxH) but the metadata says {wh[0]}x{wh[1]}")


def read_rgb(path: Path, wh: tuple[int, int]) -> np.ndarray:
    return read_scene_rgb(path, wh)


def read_ball_depth(path: Path, wh: tuple[int, int]) -> np.ndarray:
    """The float32 TIFF of distances to the camera centre, ``[H, W]`` (0 = invalid)."""
    if not path.is_file():
        raise SceneError(path, "depth file is missing")
    depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise SceneError(path, "not a readable TIFF image")
    if depth.ndim == 3:
        depth = depth[..., 0]
    if not np.issubdtype(depth.dtype, np.floating):
        raise SceneError(path, f"depth dtype {depth.dtype} but expected float32 distances in metres")
    _check(path, depth, wh)
    if not np.isfinite(depth).all() or (depth < 0).any():
        raise SceneError(path, "depth has non-finite or negative values; expected distances >= 0")
    if not (depth > 0).any():
        raise SceneError(path, "no valid depth: every value is 0 (0 marks an invalid pixel)")
    return depth.astype(np.float32)


def write_ball_depth(path: Path, distance_m: np.ndarray) -> None:
    """A float32 single-channel TIFF of distances, as the exporter writes depth (written atomically)."""
    ok, buf = cv2.imencode(".tiff", np.ascontiguousarray(distance_m, np.float32))
    if not ok:
        raise ArtifactError(path, "OpenCV could not encode a float32 TIFF")
    atomic_write_bytes(Path(path), buf.tobytes())


def read_segmentation(path: Path, wh: tuple[int, int]) -> np.ndarray:
    """Instance ids ``[H, W]`` (0 = background)."""
    return read_scene_channel(path, wh)
