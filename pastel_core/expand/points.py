"""The point sets of the view expansion (paper, Sec. 3.3): one merged static
cloud from every frame's static pixels, and each frame's moving points.

Static pixels are those the dynamic mask leaves out (all pixels when a scene
has no mask) with valid depth. They are merged with open3d, streaming over
chunks of frames so memory stays bounded: each chunk is voxel-downsampled
(open3d averages positions and colours per voxel), the chunks' results are
voxel-downsampled again on the same grid, then statistical outliers are
removed. A voxel seen by several chunks therefore gets the mean of the chunk
means, not the mean over all its points (the same when one chunk holds it).

Each merged point stands for a patch ``max(voxel, mean source footprint)``
wide, the source footprint of a pixel being ``z / f``: far surfaces are
sampled more coarsely than the voxel. The footprint rides through open3d in
the normals' first component, which open3d averages per voxel like colours.
"""

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import StageError
from pastel_core.expand.warp import SplatPoints
from pastel_core.geometry.camera import backproject_depth
from pastel_core.geometry.se3 import se3_inverse

if TYPE_CHECKING:
    import open3d as o3d


@dataclass(frozen=True)
class Frames:
    """A video's frames in pastel's conventions (arrays may be memory maps)."""

    rgb: np.ndarray  # [T, H, W, 3] uint8
    depth_m: np.ndarray  # [T, H, W] float32, 0 = invalid
    dynamic_mask: np.ndarray | None  # [T, H, W] bool, True = moving; None = all static
    cam_from_world: Float[Tensor, "T 4 4"]
    intrinsics: Float[Tensor, "T 3 3"]


@dataclass(frozen=True)
class StaticCloudStats:
    num_static_points: int  # static pixels with valid depth, all frames
    num_after_voxels: int
    num_after_outliers: int
    voxel_size_m: float


def auto_voxel_size(frames: Frames, pixels: float) -> float:
    """``pixels`` source pixels' footprint at the median valid depth (median focal length)."""
    sub = np.asarray(frames.depth_m[:, ::8, ::8])
    depth = float(np.median(sub[sub > 0])) if (sub > 0).any() else 1.0
    focal = float(torch.median(frames.intrinsics[:, [0, 1], [0, 1]]))
    return pixels * depth / focal


def _frame_points(frames: Frames, t: int, moving: bool | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points (float64), colours (uint8) and pixel footprints ``z / f`` (metres) of frame t's
    static (``moving=False``), moving (True) or all (None) valid pixels."""
    depth = np.array(frames.depth_m[t], dtype=np.float32)  # a copy: torch wants writable memory
    select = depth > 0
    if moving is None:
        pass
    elif frames.dynamic_mask is not None:
        mask = np.asarray(frames.dynamic_mask[t], dtype=bool)
        select &= mask if moving else ~mask
    elif moving:
        select[:] = False
    pts = backproject_depth(torch.from_numpy(depth).double(), frames.intrinsics[t].double(),
                            se3_inverse(frames.cam_from_world[t].double())).numpy()
    focal = 0.5 * float(frames.intrinsics[t, 0, 0] + frames.intrinsics[t, 1, 1])
    return pts[select], np.asarray(frames.rgb[t])[select], depth[select] / focal


def merge_static_cloud(
    frames: Frames, voxel_size_m: float, chunk_frames: int = 16, outlier_neighbours: int = 20,
    outlier_std_ratio: float = 2.0,
) -> tuple[SplatPoints, StaticCloudStats]:
    """The merged static cloud (module docstring); every point stands for ``voxel_size_m``."""
    if not (voxel_size_m > 0 and math.isfinite(voxel_size_m)):
        raise ValueError(f"voxel size must be a positive number of metres, got {voxel_size_m}")
    num_frames = len(frames.depth_m)
    parts = []
    total = 0
    for t0 in range(0, num_frames, chunk_frames):
        chunk = [_frame_points(frames, t, moving=False) for t in range(t0, min(num_frames, t0 + chunk_frames))]
        xyz, rgb, footprint = (np.concatenate(x) for x in zip(*chunk, strict=True))
        total += len(xyz)
        if len(xyz) == 0:
            continue
        parts.append(_cloud(xyz, rgb.astype(np.float64) / 255.0, footprint).voxel_down_sample(voxel_size_m))
    if not parts:
        raise StageError("no training frame has a static pixel with valid depth (the dynamic masks mark "
                         "everything as moving, or the depth is 0): no static cloud to merge")
    cloud = _cloud(*(np.concatenate([np.asarray(getattr(c, a)) for c in parts]) for a in ("points", "colors")),
                   np.concatenate([np.asarray(c.normals)[:, 0] for c in parts]))
    cloud = cloud.voxel_down_sample(voxel_size_m)
    after_voxels = len(cloud.points)
    if outlier_neighbours > 0 and after_voxels > outlier_neighbours:
        cloud, _ = cloud.remove_statistical_outlier(outlier_neighbours, outlier_std_ratio)
    xyz = torch.from_numpy(np.asarray(cloud.points, dtype=np.float32).copy())
    rgb = torch.from_numpy(np.round(np.asarray(cloud.colors) * 255).clip(0, 255).astype(np.uint8))
    spacing = np.maximum(np.asarray(cloud.normals)[:, 0], voxel_size_m).astype(np.float32)
    points = SplatPoints(xyz, rgb, torch.from_numpy(spacing))
    return points, StaticCloudStats(total, after_voxels, len(xyz), voxel_size_m)


def thin_cloud(points: SplatPoints, max_points: int) -> SplatPoints:
    """``points`` with at most ``max_points`` points: voxel-downsampled (open3d averages positions, colours and
    footprints per voxel) on a grid grown until few enough voxels are occupied; every point then stands for
    at least its voxel. The cloud as it is when it already fits."""
    num = len(points.points_in_world)
    if num <= max_points:
        return points
    if max_points < 1:
        return SplatPoints(points.points_in_world[:0], points.rgb[:0], points.spacing_m[:0])
    cloud = _cloud(points.points_in_world.double().numpy(), points.rgb.double().numpy() / 255.0,
                   points.spacing_m.double().numpy())
    # surfaces: occupied voxels fall with the square of their size
    voxel = float(points.spacing_m.double().median()) * math.sqrt(num / max_points)
    while True:
        thinned = cloud.voxel_down_sample(voxel)
        if len(thinned.points) <= max_points:
            break
        voxel *= 1.1
    xyz = torch.from_numpy(np.asarray(thinned.points, dtype=np.float32).copy())
    rgb = torch.from_numpy(np.round(np.asarray(thinned.colors) * 255).clip(0, 255).astype(np.uint8))
    spacing = np.maximum(np.asarray(thinned.normals)[:, 0], voxel).astype(np.float32)
    return SplatPoints(xyz, rgb, torch.from_numpy(spacing))


def moving_points(frames: Frames, t: int, static_too: bool = False) -> SplatPoints:
    """Frame t's moving points (``static_too``: all its points); each stands for its source pixel's
    footprint ``z / f``."""
    p, c, footprint = _frame_points(frames, t, moving=None if static_too else True)
    return SplatPoints(torch.from_numpy(p.astype(np.float32)), torch.from_numpy(c.copy()),
                       torch.from_numpy(footprint.astype(np.float32)))


def _cloud(xyz: np.ndarray, rgb01: np.ndarray, footprint_m: np.ndarray) -> "o3d.geometry.PointCloud":
    import open3d as o3d  # noqa: PLC0415 (0.7 s of imports, which every `pastel` command would pay)

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    cloud.colors = o3d.utility.Vector3dVector(rgb01)
    normals = np.zeros_like(xyz)
    normals[:, 0] = footprint_m
    cloud.normals = o3d.utility.Vector3dVector(normals)
    return cloud
