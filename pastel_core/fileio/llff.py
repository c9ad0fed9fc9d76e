"""LLFF ``poses_bounds.npy`` scenes, the layout of NSFF and of its Nvidia
Dynamic Scenes release (``<scene>/dense/``)::

    poses_bounds.npy     float (N, 17): per image a 3x5 matrix, row-major, then near, far
    images/              N images sorted by name (also images_<k>/ downscaled by k, or images_<W>x<H>/)
    motion_masks/        optional, one PNG per image, white = moving (NSFF)
    disp/                optional MiDaS disparity (relative, unused: depth is estimated)
    mv_images/{t:05d}/cam{k:02d}.jpg   optional, Nvidia release: rig camera k (1-12) at time t

The 3x5 matrix is ``[R | t | hwf]`` with R's columns the camera's **down,
right, backwards** axes in world, t the camera centre, and hwf = (H, W, focal)
of the full-size images (LLFF ``imgs2poses.py``; NeRF ``load_llff.py``).
"""

from pathlib import Path

import numpy as np

from pastel_core.errors import SceneError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def scene_dir(root: Path) -> Path:
    """The folder holding ``poses_bounds.npy``: the root, or its ``dense/`` (Nvidia release)."""
    root = Path(root)
    return root / "dense" if not (root / "poses_bounds.npy").is_file() and (root / "dense").is_dir() else root


def is_llff_scene(root: Path) -> bool:
    return (scene_dir(root) / "poses_bounds.npy").is_file()


def read_poses_bounds(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(world_from_llff [N, 3, 4], hwf [N, 3], near_far [N, 2])`` from ``poses_bounds.npy``."""
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise SceneError(path, f"not a readable .npy array: {exc}") from None
    if data.ndim != 2 or data.shape[1] != 17 or not len(data):
        raise SceneError(path, f"shape {data.shape} but expected (N, 17): a 3x5 pose and near, far per image")
    if not np.isfinite(data).all():
        raise SceneError(path, "non-finite values")
    mats = data[:, :15].reshape(-1, 3, 5).astype(np.float64)
    return mats[:, :, :4], mats[:, :, 4], data[:, 15:].astype(np.float64)


def cam_from_world_from_llff(world_from_llff: np.ndarray) -> np.ndarray:
    """LLFF [down, right, back | centre] camera-to-world -> pastel ``cam_from_world`` (OpenCV)."""
    down, right, back, centre = (world_from_llff[:, :, i] for i in range(4))
    rot_wc = np.stack([right, down, -back], axis=-1)  # columns: OpenCV x (right), y (down), z (forward)
    out = np.tile(np.eye(4), (len(world_from_llff), 1, 1))
    rot_cw = rot_wc.transpose(0, 2, 1)
    out[:, :3, :3] = rot_cw
    out[:, :3, 3] = -(rot_cw @ centre[..., None])[..., 0]
    return out


def multiview_image(root: Path, time_id: int, camera: int) -> Path | None:
    """``mv_images/{t:05d}/cam{k:02d}`` with any image suffix (None: absent)."""
    folder = scene_dir(root) / "mv_images" / f"{time_id:05d}"
    return next((p for s in IMAGE_SUFFIXES if (p := folder / f"cam{camera:02d}{s}").is_file()), None)


def multiview_times(root: Path) -> list[int]:
    """The times of ``mv_images/``' numbered folders, sorted (empty: no such folder)."""
    folder = scene_dir(root) / "mv_images"
    return sorted(int(p.name) for p in folder.iterdir() if p.is_dir() and p.name.isdigit()) if folder.is_dir() else []


def image_files(folder: Path) -> list[Path]:
    return sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


def images_dir(root: Path, factor: int) -> tuple[Path, int | None]:
    """``(folder, k)``: ``images_<factor>`` with k = factor when it exists, else ``images`` (k = 1), else a
    single ``images_<W>x<H>`` folder (k = None: its size decides the scale)."""
    base = scene_dir(root)
    if factor != 1 and (base / f"images_{factor}").is_dir():
        return base / f"images_{factor}", factor
    if (base / "images").is_dir():
        return base / "images", 1
    sized = sorted(p for p in base.glob("images_*x*") if p.is_dir())
    if len(sized) == 1:
        return sized[0], None
    raise SceneError(base, "no images folder (expected images/, images_<k>/ or one images_<W>x<H>/)")
