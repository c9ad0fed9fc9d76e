"""A ``GaussianScene`` initialised from the training frames, without a tracker.

* Static Gaussians: the view expansion's merged static cloud (``expand``),
  one isotropic Gaussian per point with sigma = half the point spacing. The
  cloud holds a point per source pixel at the median depth, which at
  DyCheck's size is far more than the fit's budget (690k points for 200
  frames of 360x480); where static and dynamic Gaussians together would
  exceed ``max_gaussians``, the cloud is first thinned on a coarser voxel
  grid (``expand.points.thin_cloud``) to what the dynamic ones leave.
* Dynamic Gaussians: the moving points of the canonical frame (the frame
  with the most moving pixels), subsampled to the budget. They are clustered
  into K groups by k-means; each group's centroid is followed through time
  by re-assigning every frame's moving points to the nearest predicted
  centroid (outwards from the canonical frame), which gives each basis its
  translation per frame (rotations start at the identity; the fit refines
  both). Motion logits ``-d^2 / (2 r^2)`` favour each Gaussian's own group,
  with r the median distance of points to their centroid.
"""

import numpy as np
import torch

from pastel_core.expand.points import Frames, moving_points, thin_cloud
from pastel_core.expand.warp import SplatPoints
from pastel_core.gaussians.model import GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases


def _logit(p: torch.Tensor) -> torch.Tensor:
    p = p.clamp(1e-3, 1 - 1e-3)
    return torch.log(p / (1 - p))


def gaussians_from_points(points: SplatPoints, opacity: float) -> GaussianSet:
    n = len(points.points_in_world)
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1.0
    sigma = (0.5 * points.spacing_m.float()).clamp_min(1e-4)
    return GaussianSet(points.points_in_world.float(), quats, torch.log(sigma)[:, None].expand(n, 3),
                       _logit(torch.full((n,), opacity)), _logit(points.rgb.float() / 255.0))


def kmeans(x: torch.Tensor, k: int, iterations: int = 20, seed: int = 0) -> torch.Tensor:
    """Centroids [k, 3] of points [N, 3] (k-means++ seeding, fixed seed)."""
    gen = torch.Generator().manual_seed(seed)
    centres = [x[torch.randint(len(x), (1,), generator=gen)]]
    for _ in range(1, k):
        d = torch.cdist(x, torch.cat(centres)).min(1).values ** 2
        centres.append(x[torch.multinomial(d / d.sum(), 1, generator=gen)] if float(d.sum()) > 0 else centres[-1])
    c = torch.cat(centres)
    for _ in range(iterations):
        assign = torch.cdist(x, c).argmin(1)
        for j in range(k):
            members = x[assign == j]
            if len(members):
                c[j] = members.mean(0)
    return c


def track_centroids(frames: Frames, centroids: torch.Tensor, canonical_t: int) -> torch.Tensor:
    """[K, T, 3] centroid positions, followed outwards from the canonical frame."""
    num_frames = len(frames.depth_m)
    out = torch.zeros(len(centroids), num_frames, 3)
    out[:, canonical_t] = centroids
    for order in (range(canonical_t + 1, num_frames), range(canonical_t - 1, -1, -1)):
        previous = centroids.clone()
        for t in order:
            pts = moving_points(frames, t).points_in_world.float()
            current = previous.clone()
            if len(pts):
                assign = torch.cdist(pts, previous).argmin(1)
                for j in range(len(previous)):
                    members = pts[assign == j]
                    if len(members):
                        current[j] = members.mean(0)
            out[:, t] = current
            previous = current
    return out


def init_scene(frames: Frames, static: SplatPoints, num_bases: int, max_dynamic: int, opacity: float,
               seed: int = 0, max_gaussians: int | None = None) -> GaussianScene:
    num_frames = len(frames.depth_m)
    counts = [0 if frames.dynamic_mask is None else int(np.asarray(frames.dynamic_mask[t]).sum())
              for t in range(num_frames)]
    canonical_t = int(np.argmax(counts))
    moving = moving_points(frames, canonical_t) if counts[canonical_t] else None
    if max_gaussians is not None:
        num_moving = 0 if moving is None else min(len(moving.points_in_world), max_dynamic)
        static = thin_cloud(static, max(max_gaussians - num_moving, 0))
    if moving is None or len(moving.points_in_world) == 0:
        empty = SplatPoints(torch.zeros(0, 3), torch.zeros(0, 3, dtype=torch.uint8), torch.zeros(0))
        return GaussianScene(gaussians_from_points(static, opacity), gaussians_from_points(empty, opacity),
                             torch.zeros(0, num_bases), MotionBases(num_bases, num_frames, canonical_t))
    gen = torch.Generator().manual_seed(seed)
    if len(moving.points_in_world) > max_dynamic:
        keep = torch.randperm(len(moving.points_in_world), generator=gen)[:max_dynamic].sort().values
        moving = SplatPoints(moving.points_in_world[keep], moving.rgb[keep], moving.spacing_m[keep])
    pts = moving.points_in_world.float()
    k = min(num_bases, len(pts))
    centroids = kmeans(pts, k, seed=seed)
    tracks = track_centroids(frames, centroids, canonical_t)
    translations = torch.zeros(num_bases, num_frames, 3)
    translations[:k] = tracks - centroids[:, None]
    d2 = torch.cdist(pts, centroids) ** 2
    radius2 = d2.min(1).values.median().clamp_min(1e-8)
    logits = torch.full((len(pts), num_bases), -30.0)
    logits[:, :k] = -d2 / (2 * radius2)
    return GaussianScene(gaussians_from_points(static, opacity), gaussians_from_points(moving, opacity), logits,
                         MotionBases(num_bases, num_frames, canonical_t, translations))
