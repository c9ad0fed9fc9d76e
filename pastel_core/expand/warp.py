"""Z-buffered point splatting into a pinhole camera (paper, Sec. 3.3: the
warped views ``I_warped = I_static U I_moving``).

Two steps per view, both vectorised:

1. Points: one 3x4 projection, the nearest point per pixel by one
   ``scatter_reduce`` (amin) of an int64 key ``float_bits(z) << 32 | point
   index`` (positive float32 bit patterns order like the floats; equal depths
   go to the lower index), so the result is deterministic.
2. Footprints, in image space: each point stands for a patch of the surface
   ``spacing_m`` wide (the voxel size of the merged static cloud, or a source
   pixel's footprint ``z / f`` for the moving points), which covers
   ``f spacing / z`` target pixels. A pixel's winner covers the square of
   half-width ``r = round(coverage * f spacing / (2 z))`` (at most
   ``max_radius_px``) around it. An empty pixel takes the closest square
   that contains it; a pixel with a point of its own only a square more
   than ``depth_tolerance`` nearer (a foreground surface whose cracks let the
   background through), so that neighbours at the same depth keep their own
   colours. Cost is per pixel and per offset, not per point, and
   it closes the cracks that appear when the novel camera comes closer than
   the source cameras (the end of a trajectory). A point that lost its own
   pixel to a nearer one does not splat (it is occluded there already).

Pixel centres are at integer coordinates (``geometry.conventions``); a point
lands on pixel ``floor(u + 1/2)``. Pixels nothing lands on are invalid: the
paper stores them as -1 (``paper_video``).
"""

from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Bool, Float, UInt8
from torch import Tensor

from pastel_core.geometry.conventions import INVALID_PIXEL

_EMPTY = torch.iinfo(torch.int64).max


@dataclass(frozen=True)
class SplatPoints:
    """Points to splat: world positions, colours and the surface spacing each stands for."""

    points_in_world: Float[Tensor, "N 3"]
    rgb: UInt8[Tensor, "N 3"]
    spacing_m: Float[Tensor, " N"]

    @staticmethod
    def concat(parts: "list[SplatPoints]") -> "SplatPoints":
        return SplatPoints(torch.cat([p.points_in_world for p in parts]), torch.cat([p.rgb for p in parts]),
                           torch.cat([p.spacing_m for p in parts]))


@dataclass(frozen=True)
class WarpedView:
    rgb: UInt8[Tensor, "H W 3"]  # 0 where invalid
    depth_m: Float[Tensor, "H W"]  # z in the target camera, 0 where invalid
    valid: Bool[Tensor, "H W"]


def splat_points(
    points: SplatPoints, cam_from_world: Float[Tensor, "4 4"], K: Float[Tensor, "3 3"], width: int, height: int,
    near_m: float = 1e-3, coverage: float = 1.5, max_radius_px: int = 3, depth_tolerance: float = 0.05,
) -> WarpedView:
    """Render ``points`` into one camera (see the module docstring)."""
    dtype = points.points_in_world.dtype
    rot, trans = cam_from_world[:3, :3].to(dtype), cam_from_world[:3, 3].to(dtype)
    p = torch.addmm(trans, points.points_in_world, rot.T)  # [N, 3] in the camera
    z = p[:, 2]
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    inv_z = 1.0 / z
    col = torch.floor(p[:, 0] * inv_z * fx + (cx + 0.5))
    row = torch.floor(p[:, 1] * inv_z * fy + (cy + 0.5))
    ok = (z > near_m) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    num_pixels = width * height
    idx = torch.where(ok, row * width + col, num_pixels).long()  # invalid points go to a spare slot
    key = (z.float().view(torch.int32).long() << 32) | torch.arange(len(z), dtype=torch.int64)
    keys = torch.full((num_pixels + 1,), _EMPTY, dtype=torch.int64)
    keys.scatter_reduce_(0, idx, key, "amin")
    keys = keys[:num_pixels]
    hit = keys != _EMPTY
    winner = torch.where(hit, keys & 0xFFFFFFFF, 0)
    depth = torch.where(hit, (keys >> 32).to(torch.int32).view(torch.float32), torch.inf)
    radius = torch.zeros(num_pixels, dtype=torch.int64)
    f_mean = 0.5 * (fx + fy)
    spacing_px = coverage * f_mean * points.spacing_m[winner[hit]].float() / depth[hit]
    radius[hit] = torch.round(spacing_px / 2).clamp_(0, max_radius_px).long()
    depth, winner, radius = (x.view(height, width) for x in (depth, winner, radius))
    depth, winner = _spread_footprints(depth, winner, radius, int(radius.max()) if bool(hit.any()) else 0,
                                       depth_tolerance)
    valid = torch.isfinite(depth)
    rgb = torch.where(valid[..., None], points.rgb[winner.clamp_min(0)], 0)
    return WarpedView(rgb=rgb, depth_m=torch.where(valid, depth, 0.0), valid=valid)


def _spread_footprints(depth: Tensor, winner: Tensor, radius: Tensor, max_radius: int,
                       depth_tolerance: float) -> tuple[Tensor, Tensor]:
    """Every empty pixel takes the closest winner whose square contains it; a covered pixel only a
    winner nearer by more than ``depth_tolerance`` (relative): a surface in front of it.

    Offsets are visited closest first (Euclidean, then in order); a candidate replaces the current
    choice only when more than ``depth_tolerance`` nearer, so at equal depth (a plane) the closest
    square wins. Per reach k, one padded map holds ``depth / (1 - tol)`` where ``radius >= k`` and
    inf elsewhere, so each offset costs one comparison and two selections.
    """
    if max_radius == 0:
        return depth, winner
    height, width = depth.shape
    pad = max_radius

    def padded(x: Tensor, fill) -> Tensor:
        return torch.nn.functional.pad(x, (pad, pad, pad, pad), value=fill)

    src_depth, src_winner = padded(depth, torch.inf), padded(winner, -1)
    src_radius = padded(radius, -1)
    scaled = src_depth / (1.0 - depth_tolerance)
    reachable = [None] + [torch.where(src_radius >= k, scaled, torch.inf) for k in range(1, max_radius + 1)]
    best_depth, best_winner = depth.clone(), winner.clone()
    offsets = sorted(((dy, dx) for dy in range(-max_radius, max_radius + 1) for dx in range(-max_radius, max_radius + 1)
                      if (dy, dx) != (0, 0)), key=lambda o: (o[0] ** 2 + o[1] ** 2, o))
    for dy, dx in offsets:
        window = (slice(pad + dy, pad + dy + height), slice(pad + dx, pad + dx + width))
        take = reachable[max(abs(dx), abs(dy))][window] < best_depth
        best_depth = torch.where(take, src_depth[window], best_depth)
        best_winner = torch.where(take, src_winner[window], best_winner)
    return best_depth, best_winner


def paper_video(rgb: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The paper's storage of a warped video: float32 in [0, 1], -1 where invalid."""
    out = rgb.astype(np.float32) / 255.0
    out[~valid] = INVALID_PIXEL
    return out
