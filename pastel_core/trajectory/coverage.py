"""Coverage in panorama space: how much of the sphere around P^c the novel
views add beyond what the input frames saw, and how much trajectories overlap.

The scene proxy is the panorama itself on a coarse ``[W/2, W]`` grid: each
coarse pixel's direction at the mean observed distance to P^c, or at the
median distance where no frame observed it (a sphere). Gaps of one coarse
pixel between observed ones are sampling gaps, not unseen content, and count
as observed (a 3 x 3 morphological closing, wrapping in longitude; a filled
pixel takes its observed neighbours' mean distance): the frames' points land
on the panorama sparsely where the frames are coarse or the surface lies far
from the camera relative to P^c (the 12-frame 32 x 24 test scene's points
fill 17% of the sphere at 256 x 128 and 32% once closed; the demo scenes' 44%
and 51%), and without the closing a random move that sweeps over the holes
"adds" coverage that no novel view would see anew. A camera sees a proxy
point when it projects inside the image, in front of the camera, and within
10% of the nearest proxy depth in its cell of a raster whose cells span two
proxy pixels (occlusion; finer cells would let far points through the gaps
between near ones).
Fractions are of the whole sphere, weighted by solid angle.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Bool, Float
from scipy import ndimage
from torch import Tensor

from pastel_core.artifacts.trajectory import CoverageReport
from pastel_core.geometry.equirect import pixel_center_directions, pixel_solid_angles
from pastel_core.geometry.se3 import transform_points

_F64 = torch.float64
_OCCLUSION_TOLERANCE = 1.10


@dataclass(frozen=True)
class CoverageProxy:
    points_in_world: Float[Tensor, "N 3"]
    observed: Bool[Tensor, " N"]
    solid_angle: Float[Tensor, " N"]
    width: int
    height: int


def coverage_proxy(
    distance_m: np.ndarray, frame_count: np.ndarray, world_from_pano: Float[Tensor, "4 4"],
    median_distance_m: float, width: int,
) -> CoverageProxy:
    """The coarse proxy of a full-resolution panorama (``distance_m`` 0 = unobserved)."""
    height = width // 2
    fine_h, fine_w = distance_m.shape
    rows = (np.arange(fine_h) * height // fine_h)[:, None]
    cols = (np.arange(fine_w) * width // fine_w)[None, :]
    cell = torch.from_numpy((rows * width + cols).reshape(-1))
    seen = torch.from_numpy(frame_count.reshape(-1) > 0)
    dist = torch.from_numpy(distance_m.reshape(-1).astype(np.float64))
    n_obs = torch.zeros(height * width, dtype=_F64).index_add_(0, cell[seen], torch.ones(int(seen.sum()), dtype=_F64))
    sum_d = torch.zeros(height * width, dtype=_F64).index_add_(0, cell[seen], dist[seen])
    n_obs, sum_d, observed = _close_gaps(n_obs.reshape(height, width), sum_d.reshape(height, width))
    radius = torch.where(observed, sum_d / n_obs.clamp_min(1), torch.tensor(median_distance_m, dtype=_F64))
    points_in_pano = pixel_center_directions(width, height).reshape(-1, 3) * radius[:, None]
    return CoverageProxy(transform_points(world_from_pano, points_in_pano), observed,
                         pixel_solid_angles(width, height).reshape(-1), width, height)


def _close_gaps(n_obs: Float[Tensor, "H W"], sum_d: Float[Tensor, "H W"]) -> tuple[Tensor, Tensor, Tensor]:
    """(point counts, distance sums, observed) per coarse pixel, flattened, after the 3 x 3 closing of the
    observed mask (columns wrap around, rows clamp at the poles); a pixel the closing fills gets the sums of
    its 3 x 3 neighbourhood, so its distance is its observed neighbours' mean."""
    modes = ("nearest", "wrap")
    seen = n_obs.numpy() > 0
    closed = ndimage.minimum_filter(ndimage.maximum_filter(seen, size=3, mode=modes), size=3, mode=modes) | seen
    filled = torch.from_numpy(closed & ~seen)
    n_near = torch.from_numpy(ndimage.uniform_filter(n_obs.numpy(), size=3, mode=modes) * 9)
    d_near = torch.from_numpy(ndimage.uniform_filter(sum_d.numpy(), size=3, mode=modes) * 9)
    n_obs = torch.where(filled, n_near, n_obs)
    sum_d = torch.where(filled, d_near, sum_d)
    return n_obs.reshape(-1), sum_d.reshape(-1), torch.from_numpy(closed).reshape(-1)


def seen_by_cameras(
    proxy: CoverageProxy, cam_from_world: Float[Tensor, "C 4 4"], K: Float[Tensor, "3 3"], width: int, height: int
) -> Bool[Tensor, " N"]:
    """Proxy points that any of the cameras sees (frustum and coarse occlusion)."""
    cell_px = max(1.0, 2.0 * float(K[0, 0]) * 2 * math.pi / proxy.width)  # two proxy pixels at the focal length
    cells_x = max(1, math.ceil(width / cell_px))
    cells_y = max(1, math.ceil(height / cell_px))
    # One [N, 3] x [C, 3, 3] product instead of C * N tiny ones (transform_points' broadcast).
    pts_cam = proxy.points_in_world @ cam_from_world[:, :3, :3].transpose(1, 2) + cam_from_world[:, None, :3, 3]
    z = pts_cam[..., 2]
    uvw = pts_cam @ K.T
    u = uvw[..., 0] / z.clamp_min(1e-9)
    v = uvw[..., 1] / z.clamp_min(1e-9)
    inside = (z > 1e-6) & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    cx = ((u + 0.5) / cell_px).floor().clamp(0, cells_x - 1).long()
    cy = ((v + 0.5) / cell_px).floor().clamp(0, cells_y - 1).long()
    ncell = cells_x * cells_y
    cell = torch.arange(len(cam_from_world))[:, None] * ncell + cy * cells_x + cx
    zmin = torch.full((len(cam_from_world) * ncell,), math.inf, dtype=z.dtype)
    zmin.scatter_reduce_(0, cell[inside], z[inside], "amin")
    visible = inside & (z <= _OCCLUSION_TOLERANCE * zmin[cell])
    return visible.any(0)


def coverage_report(proxy: CoverageProxy, seen: list[Bool[Tensor, " N"]]) -> CoverageReport:
    weight = proxy.solid_angle / (4 * math.pi)
    new = [s & ~proxy.observed for s in seen]
    per = [float(weight[n].sum()) for n in new]
    union = torch.stack(new).any(0) if new else torch.zeros_like(proxy.observed)
    union_fraction = float(weight[union].sum())
    ious = []
    for i in range(len(new)):
        for j in range(i + 1, len(new)):
            u = float(weight[new[i] | new[j]].sum())
            if u > 0:
                ious.append(float(weight[new[i] & new[j]].sum()) / u)
    return CoverageReport(
        observed_fraction=float(weight[proxy.observed].sum()), new_fraction=union_fraction,
        per_trajectory_new_fraction=tuple(per),
        redundancy=sum(per) / union_fraction if union_fraction > 0 else 1.0,
        mean_pairwise_iou=float(np.mean(ious)) if ious else 0.0,
    )


def steps_for_coverage(num_steps: int, stride: int) -> list[int]:
    """Every ``stride``-th step and the last one."""
    return sorted(set(range(0, num_steps, stride)) | {num_steps - 1})
