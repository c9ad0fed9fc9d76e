"""Reader of DyCheck iPhone scenes, exactly as the DyCheck authors ship them.

Reads the JSON files into validated models and images, depth and masks into
arrays, with one typed error per problem that names the file. Conversion to
pastel's conventions happens in ``pastel_core/scenes/dycheck.py``; the paths
come from ``dycheck_layout``.
"""

import json
from pathlib import Path
from typing import Annotated, Any, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pastel_core.errors import SceneError
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.images import read_scene_mask, read_scene_rgb
from pastel_core.fileio.resample import resize_depth

_M = TypeVar("_M", bound=BaseModel)
_Vec3 = tuple[float, float, float]
#: A frame id names files (rgb/2x/<id>.png, camera/<id>.json): one plain name, never a path.
_ItemId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")]


class NerfiesCamera(BaseModel):
    """``camera/<id>.json``: ``orientation`` is world-to-camera (OpenCV rows),
    ``position`` the camera centre; intrinsics at 1x, corner-origin pixels."""

    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)
    orientation: tuple[_Vec3, _Vec3, _Vec3]
    position: _Vec3
    focal_length: float = Field(gt=0)
    principal_point: tuple[float, float]
    image_size: tuple[int, int] = Field(description="[W, H] at 1x.")
    skew: float = 0.0
    pixel_aspect_ratio: float = Field(1.0, gt=0)
    radial_distortion: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tangential_distortion: tuple[float, float] = (0.0, 0.0)


class DycheckSplit(BaseModel):
    """``splits/<split>.json``."""

    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)
    frame_names: tuple[_ItemId, ...]
    camera_ids: tuple[int, ...]
    time_ids: tuple[int, ...]


class DycheckDataset(BaseModel):
    """``dataset.json``."""

    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)
    count: int = Field(ge=0)
    num_exemplars: int = Field(ge=0)
    ids: tuple[_ItemId, ...]
    train_ids: tuple[_ItemId, ...]
    val_ids: tuple[_ItemId, ...] = ()


class DycheckSceneJson(BaseModel):
    """``scene.json``: normalised ``p' = (p - center) * scale``; near/far already x scale."""

    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)
    center: _Vec3
    scale: float = Field(gt=0)
    near: float = Field(gt=0)
    far: float = Field(gt=0)


class DycheckExtra(BaseModel):
    """``extra.json``: bbox and lookat are normalised; ``up`` is in raw world."""

    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)
    factor: int = Field(2, ge=1)
    fps: float = Field(gt=0)
    bbox: tuple[_Vec3, _Vec3] | None = None
    lookat: _Vec3 | None = None
    up: _Vec3


def read_json(path: Path) -> Any:
    """Parse a JSON file; ``SceneError`` naming it when missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(path, "file is missing")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(path, f"malformed JSON: {exc}") from exc


def read_model(path: Path, model: type[_M]) -> _M:
    """Parse and validate a JSON file against a pydantic model."""
    data = read_json(path)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, err['loc'])) or '<root>'}: {err['msg']}" for err in exc.errors()[:4]
        )
        raise SceneError(path, f"unexpected content for {model.__name__} ({problems})") from None


def read_camera(root: Path, item: str) -> NerfiesCamera:
    return read_model(layout.camera_path(root, item), NerfiesCamera)


def read_split(root: Path, split: str) -> DycheckSplit:
    path = layout.split_path(root, split)
    result = read_model(path, DycheckSplit)
    n = len(result.frame_names)
    if len(result.camera_ids) != n or len(result.time_ids) != n:
        raise SceneError(path, f"{n} frame_names, {len(result.camera_ids)} camera_ids and "
                               f"{len(result.time_ids)} time_ids; expected equal lengths")
    return result


def read_rgb(root: Path, factor: int, item: str, expected_wh: tuple[int, int]) -> np.ndarray:
    """``rgb/<factor>x/<id>.png`` as uint8 ``[H, W, 3]`` (alpha dropped)."""
    return read_scene_rgb(layout.rgb_path(root, factor, item), expected_wh)


def read_depth(root: Path, factor: int, item: str, expected_wh: tuple[int, int]) -> np.ndarray:
    """``depth/<factor>x/<id>.npy`` as float32 ``[H, W]`` z-depth in raw world
    units (0 = invalid). Falls back to the 1x file downscaled as DyCheck does
    (INTER_AREA; zero wherever the downscaled validity is not 1)."""
    path = layout.depth_path(root, factor, item)
    if not path.is_file() and factor != 1 and layout.depth_path(root, 1, item).is_file():
        w1, h1 = expected_wh[0] * factor, expected_wh[1] * factor
        return resize_depth(read_depth(root, 1, item, (w1, h1)), expected_wh)
    if not path.is_file():
        raise SceneError(path, "depth file is missing")
    try:
        depth = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise SceneError(path, f"not a readable .npy array: {exc}") from None
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
        raise SceneError(path, f"depth {depth.shape} {depth.dtype} but expected float (H, W, 1)")
    _check_size(path, depth.shape, expected_wh)
    if not np.isfinite(depth).all():
        raise SceneError(path, f"{int((~np.isfinite(depth)).sum())} non-finite depth values")
    if (depth < 0).any():
        raise SceneError(path, f"negative depth (min {float(depth.min()):.3g}); expected z-depth >= 0")
    if not (depth > 0).any():
        raise SceneError(path, "no valid depth: every value is 0 (0 marks an invalid pixel)")
    return depth.astype(np.float32)


def read_mask(path: Path, expected_wh: tuple[int, int]) -> np.ndarray:
    """A 0/255 PNG mask as bool ``[H, W]``."""
    return read_scene_mask(path, expected_wh)


def _check_size(path: Path, hw: tuple[int, ...], expected_wh: tuple[int, int]) -> None:
    if (hw[1], hw[0]) != tuple(expected_wh):
        raise SceneError(path, f"size {hw[1]}x{hw[0]} (WxH) but the camera expects "
                               f"{expected_wh[0]}x{expected_wh[1]}")
