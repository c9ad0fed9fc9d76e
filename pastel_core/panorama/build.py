"""Build the panorama of a video: spherical centre, equirectangular projection
of every frame's points, z-buffer towards the centre, per-pixel frame counts
and the per-frame projected point sets M_t (paper, Sec. 3.1).

Two streaming passes over the frames, each in chunks of frames, so memory
stays bounded by ``chunk_points`` whatever the video length:

1. The spherical centre P^c: per frame, drop the nearest ``near_fraction`` of
   its valid pixels by depth, then average the 3D points that remain over all
   frames. The percentile is taken **per frame**: the paper's aim is to discount
   foreground (dynamic) objects, which are near *within each frame*; a global
   threshold would instead drop whole frames that happen to be closer to the
   scene and bias P^c towards the far frames. Per frame also needs no global
   sort. The sum of a frame's points needs no back-projection:
   ``sum_j (C + z_j R^T K^-1 [u_j, v_j, 1]) = n C + R^T K^-1 sum_j z_j [u_j, v_j, 1]``.
   The median distance to P^c (for the search radius R) is taken over a fixed
   regular subsample of the pixels (every ``median_stride``-th row and column).
2. Projection: ``p_in_pano = z (A_t [u, v, 1]) + b_t`` with one 3x3 ``A_t`` and
   offset ``b_t`` per frame, angles, pixel index, and one ``scatter_reduce``
   (amin) of an int64 key ``float_bits(distance) << 24 | rgb24`` per point: the
   nearest point's distance and colour in a single deterministic pass
   (positive float32 bit patterns order like the floats).

M_t is kept as the convex hull of frame t's points in Omega_R, in integer
panorama pixels: the trajectory search maximises a linear function over M_t,
and the maximum of a linear function over a point set is attained on its hull.
The hull of integer points equals the hull of each row's leftmost and
rightmost point, so two per-row reductions and one small ``cv2.convexHull``
per frame give it exactly (at pixel precision).

Omega_R (the paper's "valid region", a reading of "a valid search radius
constraint R based on the 3D scene depth"): the points of frame t whose depth
reaches at least to within R of the spherical centre's depth in that frame,
``z >= z_t(P^c) - R`` with ``R = median(|p - P^c|) tan(alpha / 2)``. Nearer
points are foreground between the camera and the scene; seen from P^c they
lie towards the cameras, at the panorama's left and right edges, and would
otherwise win the horizontal searches with views blocked by them. In
room-scale scenes a frame's Omega_R points can still span more than half the
panorama (``frames_spanning_half_width`` counts them).
"""

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.geometry.camera import pixel_grid
from pastel_core.geometry.equirect import pixel_solid_angles
from pastel_core.geometry.se3 import camera_centers
from pastel_core.panorama.frame import estimate_world_up, mean_viewing_direction, pano_from_world

_F32 = torch.float32
_EMPTY_KEY = torch.iinfo(torch.int64).max
_POINT_ID_BITS = 40  # z-buffer key: 23 bits of distance, then the point id t * N + pixel


@dataclass(frozen=True)
class PanoramaInputs:
    """A video's frames in pastel's conventions (arrays may be memory maps)."""

    depth_m: np.ndarray  # [T, H, W] float32 z-depth, 0 = invalid
    rgb: np.ndarray  # [T, H, W, 3] uint8
    cam_from_world: Float[Tensor, "T 4 4"]
    intrinsics: Float[Tensor, "T 3 3"]
    world_up: Float[Tensor, "3"] | None  # from the dataset, or None to estimate


@dataclass(frozen=True)
class PanoramaBuild:
    centre_in_world: Float[Tensor, "3"]
    world_up: Float[Tensor, "3"]
    pano_from_world: Float[Tensor, "4 4"]
    rgb: np.ndarray  # [Hp, Wp, 3] uint8, nearest point to the centre; 0 where unobserved
    distance_m: np.ndarray  # [Hp, Wp] float32 distance to the centre; 0 where unobserved
    frame_count: np.ndarray  # [Hp, Wp] uint16 frames that observed the pixel
    hull_uv: np.ndarray  # [K, 2] int32 hull vertices of all frames, (col, row)
    hull_offsets: np.ndarray  # [T + 1] int64: frame t's hull is hull_uv[off[t]:off[t + 1]]
    median_distance_m: float
    search_radius_m: float
    num_points: int
    observed_fraction: float  # solid-angle-weighted fraction of the sphere observed
    frames_spanning_half_width: int  # frames whose M_t hull spans more than half the width


def _frame_chunks(num_frames: int, pixels_per_frame: int, chunk_points: int):
    step = max(1, chunk_points // max(1, pixels_per_frame))
    for start in range(0, num_frames, step):
        yield start, min(num_frames, start + step)


def _homogeneous_pixels(height: int, width: int) -> Float[Tensor, "N 3"]:
    uv = pixel_grid(height, width, dtype=torch.float64).reshape(-1, 2)
    return torch.cat([uv, torch.ones_like(uv[:, :1])], -1)


def spherical_centre(
    inputs: PanoramaInputs, near_fraction: float, chunk_points: int, median_stride: int
) -> tuple[Float[Tensor, "3"], float]:
    """P^c (mean of each frame's far ``1 - near_fraction`` points) and the
    median distance to it over a regular pixel subsample."""
    num_frames, height, width = inputs.depth_m.shape
    pix = _homogeneous_pixels(height, width)  # [N, 3] float64
    pix32 = pix.to(_F32)
    num_pix = height * width
    inv_K = torch.linalg.inv(inputs.intrinsics)
    world_from_cam_rot = inputs.cam_from_world[:, :3, :3].transpose(1, 2)
    centres = camera_centers(inputs.cam_from_world)
    sub = (torch.arange(0, height, median_stride)[:, None] * width + torch.arange(0, width, median_stride)).reshape(-1)
    total = torch.zeros(3, dtype=torch.float64)
    count = 0
    samples = []
    for t0, t1 in _frame_chunks(num_frames, height * width, chunk_points):
        depth = torch.from_numpy(np.array(inputs.depth_m[t0:t1], dtype=np.float32)).reshape(t1 - t0, -1)
        # Keep exactly the n - k farthest valid pixels (k = near_fraction * n); among ties at the threshold
        # the lowest pixel indices count as nearer (a stable sort's order), so the result is deterministic.
        valid = depth > 0
        n_valid = valid.sum(1)
        ks = (near_fraction * n_valid).long()
        if bool((n_valid == num_pix).all()) and bool((ks == ks[0]).all()) and int(ks[0]) > 0:
            threshold = torch.kthvalue(depth, int(ks[0]), dim=1).values[:, None]  # one call per chunk
        else:
            threshold = torch.stack([
                torch.kthvalue(depth[i][valid[i]], int(k)).values if k > 0 else torch.tensor(0.0)
                for i, k in enumerate(ks.tolist())])[:, None]
        # threshold > 0 whenever k > 0, so these exclude invalid (zero) pixels by themselves.
        above = depth > threshold if int(ks.min()) > 0 else valid & (depth > threshold)
        ties = depth == threshold if int(ks.min()) > 0 else valid & (depth == threshold)
        need = (n_valid - ks - above.sum(1))[:, None]
        n_ties = ties.sum(1, keepdim=True)
        if bool((n_ties == need).all()):  # the usual case: every tie is kept (often just the k-th value)
            keep = above | ties
        else:
            keep = above | (ties & (ties.flip(1).cumsum(1).flip(1) <= need))
        kept = torch.where(keep, depth, 0.0)
        n_keep = (n_valid - ks).to(torch.float64)  # [F]: exactly n - k kept by construction
        weighted = (kept @ pix32).to(torch.float64)  # [F, 3]: sum of z [u, v, 1] over kept pixels
        sl = slice(t0, t1)
        sums = n_keep[:, None] * centres[sl] + (world_from_cam_rot[sl] @ (inv_K[sl] @ weighted[..., None]))[..., 0]
        total += sums.sum(0)
        count += int(n_keep.sum())
        zs = depth[:, sub].to(torch.float64)  # [F, S]
        rays = pix[sub] @ inv_K[sl].transpose(1, 2)  # [F, S, 3], z = 1
        pts = centres[sl, None] + (zs[..., None] * rays) @ world_from_cam_rot[sl].transpose(1, 2)
        samples.append(pts[zs > 0])
    if count == 0:
        raise ValueError("no valid depth in any frame: cannot place the spherical centre")
    centre = total / count
    median = float(torch.cat(samples).sub_(centre).norm(dim=-1).median())
    return centre, median


def build_panorama(
    inputs: PanoramaInputs,
    width: int,
    height: int,
    near_fraction: float,
    alpha_rad: float,
    chunk_points: int = 4_000_000,
    median_stride: int = 8,
) -> PanoramaBuild:
    """The panorama of ``inputs`` at ``width x height`` (see the module docstring)."""
    num_frames, img_h, img_w = inputs.depth_m.shape
    world_up = inputs.world_up if inputs.world_up is not None else estimate_world_up(inputs.cam_from_world)
    world_up = (world_up / world_up.norm()).to(torch.float64)
    centre, median = spherical_centre(inputs, near_fraction, chunk_points, median_stride)
    search_radius = median * math.tan(alpha_rad / 2)
    pano_T = pano_from_world(centre, world_up, mean_viewing_direction(inputs.cam_from_world))

    # Per frame t: p_in_pano = z * (A_t [u, v, 1]) + b_t.
    rot_pano = pano_T[:3, :3]
    inv_K = torch.linalg.inv(inputs.intrinsics)
    A = (rot_pano @ inputs.cam_from_world[:, :3, :3].transpose(1, 2) @ inv_K).to(_F32)
    cam_centres = camera_centers(inputs.cam_from_world)
    b = ((cam_centres - centre) @ rot_pano.T).to(_F32)  # [T, 3]
    centre_depth = (inputs.cam_from_world[:, :3, :3] @ centre + inputs.cam_from_world[:, :3, 3])[:, 2]  # [T]
    # Omega_R: z >= depth of P^c - R; the floor keeps invalid (zero-depth) pixels out by itself.
    omega_min = (centre_depth - search_radius).clamp_min(1e-6).to(_F32)
    pix = _homogeneous_pixels(img_h, img_w).to(_F32).T.contiguous()  # [3, N]
    num_pix = img_h * img_w
    dummy = height * width  # invalid pixels scatter into this extra slot
    if num_frames * num_pix >= 1 << _POINT_ID_BITS:
        raise ValueError(f"{num_frames * num_pix} points exceed the z-buffer key's {_POINT_ID_BITS}-bit point ids")

    keys = torch.full((dummy + 1,), _EMPTY_KEY, dtype=torch.int64)
    frame_count = torch.zeros(dummy + 1, dtype=torch.int32)
    hull_parts: list[np.ndarray] = []
    hull_sizes = np.zeros(num_frames, np.int64)
    num_points = spanning_half = 0
    u_scale, v_scale = width / (2 * math.pi), -height / math.pi
    u_offset, v_offset = torch.tensor(width / 2, dtype=_F32), torch.tensor(height / 2, dtype=_F32)
    point_ids = None
    id_offset = 0
    for t0, t1 in _frame_chunks(num_frames, num_pix, chunk_points):
        nf = t1 - t0
        if point_ids is None or point_ids.shape[0] < nf:
            point_ids = torch.arange(nf * num_pix, dtype=torch.int64).view(nf, num_pix)
            id_offset = 0
        z = torch.from_numpy(np.array(inputs.depth_m[t0:t1], dtype=np.float32)).reshape(nf, num_pix)
        valid = z > 0  # [F, N]
        in_omega = z >= omega_min[t0:t1, None]  # Omega_R (module docstring)
        p = torch.matmul(A[t0:t1], pix).mul_(z[:, None]).add_(b[t0:t1, :, None])  # [F, 3, N] (addcmul: slower)
        x, y, zz = p.unbind(1)
        rho = torch.hypot(x, y)
        dist = torch.hypot(rho, zz)
        # u in [0, W]: theta = pi exactly maps to the last column instead of wrapping to 0.
        col = torch.add(u_offset, torch.atan2(y, x), alpha=u_scale).to(torch.int32).clamp_(max=width - 1)
        row = torch.add(v_offset, torch.atan2(zz, rho), alpha=v_scale).to(torch.int32).clamp_(0, height - 1)
        del p, x, y, zz, rho
        idx = row * width + col
        all_valid = bool(valid.all())
        idx = (idx if all_valid else torch.where(valid, idx, dummy)).long()  # [F, N]
        # Key: nearest first (distance's float bits without the 8 lowest mantissa bits), then the point id.
        point_ids[:nf].add_(t0 * num_pix - id_offset)  # this chunk's global ids t * N + pixel
        id_offset = t0 * num_pix
        key = torch.add(point_ids[:nf], (dist.view(torch.int32) >> 8).to(torch.int64), alpha=1 << _POINT_ID_BITS)
        keys.scatter_reduce_(0, idx.reshape(-1), key.reshape(-1), "amin")
        del key, dist
        num_points += nf * num_pix if all_valid else int(valid.sum())

        # M_t hulls: per (frame, row) leftmost and rightmost column of the Omega_R points.
        seg = (row + (torch.arange(nf, dtype=torch.int32) * height)[:, None]).reshape(-1).long()
        row_min = torch.full((nf * height,), width, dtype=torch.int32)
        row_max = torch.full((nf * height,), -1, dtype=torch.int32)
        row_min.scatter_reduce_(0, seg, torch.where(in_omega, col, width).reshape(-1), "amin")
        row_max.scatter_reduce_(0, seg, torch.where(in_omega, col, -1).reshape(-1), "amax")
        row_min, row_max = row_min.reshape(nf, height).numpy(), row_max.reshape(nf, height).numpy()
        for i, t in enumerate(range(t0, t1)):
            frame_count.index_put_((idx[i],), frame_count[idx[i]] + 1)  # +1 once per pixel per frame
            rows = np.nonzero(row_max[i] >= 0)[0]
            if rows.size == 0:
                continue
            cand = np.concatenate([np.stack([row_min[i, rows], rows], -1), np.stack([row_max[i, rows], rows], -1)])
            hull = cv2.convexHull(cand.astype(np.int32)).reshape(-1, 2)
            hull_parts.append(hull)
            hull_sizes[t] = len(hull)
            spanning_half += int(hull[:, 0].max() - hull[:, 0].min()) > width // 2

    keys, frame_count = keys[:dummy], frame_count[:dummy]
    observed = keys != _EMPTY_KEY
    winner = torch.where(observed, keys & ((1 << _POINT_ID_BITS) - 1), 0)  # global point id t * N + pixel
    dist_bits = torch.where(observed, (keys >> _POINT_ID_BITS) << 8, 0).to(torch.int32)
    distance = dist_bits.view(_F32).reshape(height, width)
    rgb_flat = inputs.rgb.reshape(num_frames * num_pix, 3)
    win = winner[observed].numpy()
    rgb_pano = np.zeros((height * width, 3), np.uint8)
    rgb_pano[observed.numpy()] = rgb_flat[win]
    solid = pixel_solid_angles(width, height)
    observed_fraction = float(solid.reshape(-1)[observed].sum() / (4 * math.pi))
    offsets = np.concatenate([[0], np.cumsum(hull_sizes)])
    hull_uv = np.concatenate(hull_parts).astype(np.int32) if hull_parts else np.zeros((0, 2), np.int32)
    return PanoramaBuild(
        centre_in_world=centre, world_up=world_up, pano_from_world=pano_T,
        rgb=rgb_pano.reshape(height, width, 3), distance_m=distance.numpy().copy(),
        frame_count=frame_count.clamp_(max=65535).numpy().astype(np.uint16).reshape(height, width),
        hull_uv=hull_uv, hull_offsets=offsets.astype(np.int64), median_distance_m=median,
        search_radius_m=search_radius, num_points=num_points, observed_fraction=observed_fraction,
        frames_spanning_half_width=spanning_half,
    )
