"""Writer of scenes in the DyCheck iPhone layout (``dycheck_layout``), used by
the synthetic scene generator.

Conversions at this boundary: pastel's ``cam_from_world`` and ``K`` become a
Nerfies camera (``orientation`` = world-to-camera rotation, ``position`` =
camera centre, principal point in DyCheck's corner-origin frame, i.e. pastel's
``cx + 0.5``); masks become 0/255 PNGs; the 2x images follow DyCheck: RGB by
``cv2.INTER_AREA``, depth by 2x2 block mean with 0 where the block straddles
a depth edge. Every file goes through ``atomic`` or ``images.write_png``; a
whole scene is written into a hidden sibling folder and renamed at the end.
"""

import contextlib
import json
import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import ShapeError
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.atomic import atomic_open, atomic_write_text
from pastel_core.fileio.images import write_png
from pastel_core.geometry.se3 import camera_centers

#: A 2x2 depth block whose max/min exceeds this is an edge and stored as 0.
DEPTH_EDGE_RATIO = 1.02


def _floats(values) -> list[float]:
    """Plain Python floats, with -0.0 written as 0.0."""
    return [float(v) + 0.0 for v in values]


def write_json(path: Path, payload: object) -> None:
    """Indented, key-sorted JSON, written atomically."""
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True) + "\n")


@contextlib.contextmanager
def staging_dir(out_dir: Path) -> Iterator[Path]:
    """Yield a hidden sibling folder to write a scene into; on success it is
    renamed to ``out_dir``, on failure removed.

    Raises:
        FileExistsError: if ``out_dir`` exists and is not an empty folder.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise FileExistsError(f"{out_dir}: exists and is not an empty folder; refusing to overwrite a scene")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".partial", dir=out_dir.parent))
    try:
        yield tmp
        if out_dir.exists():
            out_dir.rmdir()  # empty (checked above); fails loudly if someone filled it meanwhile
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


class BackgroundWriter:
    """Runs write calls on one worker thread so PNG encoding and fsync overlap
    the caller's compute; at most ``max_pending`` calls wait (bounded memory).
    Leaving the ``with`` block waits for all calls and re-raises the first error.
    """

    def __init__(self, max_pending: int = 16) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dycheck-writer")
        self._slots = threading.BoundedSemaphore(max_pending)
        self._futures: list[Future] = []

    def submit(self, fn: Callable[..., None], *args, **kwargs) -> None:
        self._raise_first_error(done_only=True)
        self._slots.acquire()
        future = self._pool.submit(fn, *args, **kwargs)
        future.add_done_callback(lambda _: self._slots.release())
        self._futures.append(future)

    def _raise_first_error(self, done_only: bool) -> None:
        pending = []
        for future in self._futures:
            if done_only and not future.done():
                pending.append(future)
                continue
            future.result()  # raises the worker's exception here
        self._futures = pending

    def __enter__(self) -> "BackgroundWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                self._raise_first_error(done_only=False)
        finally:
            self._pool.shutdown(wait=True, cancel_futures=exc_type is not None)


def nerfies_camera(cam_from_world: Float[Tensor, "4 4"], K: Float[Tensor, "3 3"], width: int, height: int) -> dict:
    """Nerfies/DyCheck camera dict of a pastel camera (1x image size).

    >>> import torch
    >>> from pastel_core.geometry.camera import intrinsics_matrix
    >>> K = intrinsics_matrix(50.0, 50.0, 31.5, 23.5)
    >>> cam = nerfies_camera(torch.eye(4, dtype=torch.float64), K, 64, 48)
    >>> cam["principal_point"], cam["position"]
    ([32.0, 24.0], [0.0, 0.0, 0.0])
    """
    cam_from_world = cam_from_world.to(torch.float64)
    rot = cam_from_world[:3, :3]
    position = camera_centers(cam_from_world)
    if abs(float(K[0, 0]) - float(K[1, 1])) > 1e-9 * float(K[0, 0]):
        raise ValueError(f"fx={float(K[0, 0])} fy={float(K[1, 1])} but the writer stores square pixels only")
    return {
        "orientation": [_floats(row) for row in rot.tolist()],
        "position": _floats(position.tolist()),
        "focal_length": float(K[0, 0]) + 0.0,
        "principal_point": [float(K[0, 2]) + 0.5, float(K[1, 2]) + 0.5],
        "skew": float(K[0, 1]) + 0.0,
        "pixel_aspect_ratio": 1.0,
        "radial_distortion": [0.0, 0.0, 0.0],
        "tangential_distortion": [0.0, 0.0],
        "image_size": [int(width), int(height)],
    }


def downscale_rgb(rgb_u8: np.ndarray, factor: int = 2) -> np.ndarray:
    """DyCheck's smaller image: ``cv2.resize(..., INTER_AREA)``."""
    height, width = rgb_u8.shape[:2]
    return cv2.resize(rgb_u8, (width // factor, height // factor), interpolation=cv2.INTER_AREA)


def downscale_depth(
    depth_m: np.ndarray, factor: int = 2, edge_ratio: float = DEPTH_EDGE_RATIO, surface_id: np.ndarray | None = None
) -> np.ndarray:
    """Block mean of a z-depth map; 0 (invalid) where a block has an invalid
    pixel or straddles a depth edge, like DyCheck's zeroed edge pixels.

    With ``surface_id`` (the renderer's object index per pixel) an edge is
    exact: the block mixes surfaces. Without it, ``max / min > edge_ratio``
    decides, which also rejects steep but smooth surfaces at low resolution.
    """
    height, width = depth_m.shape
    if height % factor or width % factor:
        raise ShapeError("depth_m", depth_m.shape, f"(H, W) divisible by {factor}")

    def blocks_of(x: np.ndarray) -> np.ndarray:
        b = x.reshape(height // factor, factor, width // factor, factor).transpose(0, 2, 1, 3)
        return b.reshape(height // factor, width // factor, factor * factor)

    blocks = blocks_of(depth_m).astype(np.float64)
    low, high = blocks.min(-1), blocks.max(-1)
    if surface_id is None:
        valid = (low > 0) & (high <= edge_ratio * low)
    else:
        ids = blocks_of(surface_id)
        valid = (low > 0) & (ids.min(-1) == ids.max(-1))
    return np.where(valid, blocks.mean(-1), 0.0).astype(np.float32)


def downscale_mask(mask: np.ndarray, factor: int = 2) -> np.ndarray:
    """True where any pixel of the ``factor x factor`` block is True."""
    height, width = mask.shape
    return mask.reshape(height // factor, factor, width // factor, factor).any(axis=(1, 3))


def _mask_png(mask: np.ndarray) -> np.ndarray:
    return np.where(mask, 255, 0).astype(np.uint8)


def write_rgb(root: Path, item: str, rgb_u8: np.ndarray) -> None:
    """``rgb/1x`` and ``rgb/2x`` RGBA PNGs (alpha 255) of an RGB uint8 image."""
    if rgb_u8.dtype != np.uint8 or rgb_u8.ndim != 3 or rgb_u8.shape[-1] != 3:
        raise ShapeError("rgb_u8", rgb_u8.shape, "(H, W, 3) uint8")
    rgba = np.concatenate([rgb_u8, np.full(rgb_u8.shape[:2] + (1,), 255, np.uint8)], axis=-1)
    write_png(layout.rgb_path(root, 1, item), rgba)
    write_png(layout.rgb_path(root, 2, item), downscale_rgb(rgba))


def write_depth(root: Path, item: str, depth_m: np.ndarray, surface_id: np.ndarray | None = None) -> None:
    """``depth/1x`` and ``depth/2x`` float32 ``(H, W, 1)`` z-depth in metres."""
    if depth_m.ndim != 2:
        raise ShapeError("depth_m", depth_m.shape, "(H, W)")
    for factor, data in ((1, depth_m.astype(np.float32)), (2, downscale_depth(depth_m, surface_id=surface_id))):
        with atomic_open(layout.depth_path(root, factor, item)) as handle:
            np.save(handle, data[..., None])


def write_dynamic_mask(root: Path, item: str, moving: np.ndarray) -> None:
    """``mask/1x`` and ``mask/2x``: 255 where a moving object is seen."""
    write_png(layout.dynamic_mask_path(root, 1, item), _mask_png(moving))
    write_png(layout.dynamic_mask_path(root, 2, item), _mask_png(downscale_mask(moving)))


def write_covisibility(
    root: Path, split: str, item: str, covisible: np.ndarray, unseen: np.ndarray, factor: int = 2
) -> None:
    """``covisible/2x/<split>`` and ``unseen/2x/<split>`` 0/255 PNGs."""
    write_png(layout.covisible_path(root, factor, split, item), _mask_png(covisible))
    write_png(layout.unseen_path(root, factor, split, item), _mask_png(unseen))


def write_camera(
    root: Path,
    item: str,
    cam_from_world: Float[Tensor, "4 4"],
    K: Float[Tensor, "3 3"],
    width: int,
    height: int,
) -> None:
    write_json(layout.camera_path(root, item), nerfies_camera(cam_from_world, K, width, height))


def write_split(root: Path, split: str, items: Sequence[tuple[int, int]]) -> list[str]:
    """``splits/<split>.json`` of ``(camera_id, time_id)`` pairs; returns the ids."""
    names = [layout.item_id(c, t) for c, t in items]
    write_json(
        layout.split_path(root, split),
        {
            "frame_names": names,
            "camera_ids": [int(c) for c, _ in items],
            "time_ids": [int(t) for _, t in items],
        },
    )
    return names


def write_dataset_json(root: Path, train_ids: list[str], val_ids: list[str], beyond_ids: list[str]) -> None:
    ids = train_ids + val_ids  # DyCheck lists train and val
    write_json(
        layout.dataset_json_path(root),
        {
            "count": len(ids),
            "num_exemplars": len(train_ids),
            "ids": ids,
            "train_ids": train_ids,
            "val_ids": val_ids,
            "beyond_ids": beyond_ids,
        },
    )


def write_metadata_json(root: Path, items: Sequence[tuple[int, int]]) -> None:
    write_json(
        layout.metadata_json_path(root),
        {layout.item_id(c, t): {"warp_id": int(t), "appearance_id": int(t), "camera_id": int(c)} for c, t in items},
    )


def write_scene_json(root: Path, center_m: Sequence[float], scale: float, near_m: float, far_m: float) -> None:
    """DyCheck normalisation ``p' = (p - center) scale``; near/far stored scaled."""
    write_json(
        layout.scene_json_path(root),
        {
            "center": _floats(center_m),
            "scale": float(scale),
            "near": float(near_m * scale),
            "far": float(far_m * scale),
        },
    )


def write_extra_json(
    root: Path,
    *,
    factor: int,
    fps: float,
    bbox_normalised: Sequence[Sequence[float]],
    lookat_normalised: Sequence[float],
    up: Sequence[float],
) -> None:
    write_json(
        layout.extra_json_path(root),
        {
            "factor": int(factor),
            "fps": float(fps),
            "bbox": [_floats(corner) for corner in bbox_normalised],
            "lookat": _floats(lookat_normalised),
            "up": _floats(up),
        },
    )


def write_provenance(root: Path, payload: dict) -> None:
    write_json(layout.synth_json_path(root), payload)
