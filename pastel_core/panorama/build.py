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
   sort: an exact two-level radix select on the depth's float bits finds the
   k-th depth of each frame (``kernels.frame_far_sums``). The sum of a frame's
   points needs no back-projection:
   ``sum_j (C + z_j R^T K^-1 [u_j, v_j, 1]) = n C + R^T K^-1 sum_j z_j [u_j, v_j, 1]``.
   The median distance to P^c (for the search radius R) is taken over a fixed
   regular subsample of the pixels (every ``median_stride``-th row and column).
2. Projection (``kernels.project_frames``, one fused pass per point):
   ``p_in_pano = z (A_t [u, v, 1]) + b_t`` with one 3x3 ``A_t`` and offset
   ``b_t`` per frame, angles, pixel index, and a z-buffer minimum of an int64
   key ``(float_bits(distance) >> 8) << 40 | t * N + pixel`` per point: the
   nearest point's distance and its id (hence colour) in one deterministic
   pass (positive float32 bit patterns order like the floats; equal
   distances go to the lower id). The same pass counts each panorama pixel
   once per frame and records the M_t row extremes.

M_t is kept as the convex hull of frame t's points in Omega_R, in integer
panorama pixels: the trajectory search maximises a linear function over M_t,
and the maximum of a linear function over a point set is attained on its hull.
The hull of integer points equals the hull of each row's leftmost and
rightmost point, so the per-row extremes and a monotone chain over them
(``kernels.row_extreme_hulls``) give it exactly (at pixel precision).

Omega_R (the paper's "valid region", a reading of "a valid search radius
constraint R based on the 3D scene depth" that keeps the start point "a safe
distance from foreground objects"; ``panorama.omega`` has the other reading
and the relaxation of R where a scene leaves the region empty): the points
of frame t at least R beyond
the spherical centre's depth in that frame, ``z >= z_t(P^c) + R`` with
``R = median(|p - P^c|) tan(alpha / 2)``: the background behind P^c. Nearer
points (foreground between the camera and P^c, and the floor or walls beside
the camera) lie, seen from P^c, towards the cameras or sideways; with them,
every frame's M_t wrapped around the panorama (all 48 frames of each demo
scene spanned over half its width with ``z >= z_t(P^c) - R``) and the search
of Eq. 6 picked arbitrary frames. With this reading no demo frame spans half
the width (``frames_spanning_half_width``), and the horizontal searches pick
the first and last frames of a panning video.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import StageError
from pastel_core.geometry.camera import pixel_grid
from pastel_core.geometry.equirect import pixel_solid_angles
from pastel_core.geometry.se3 import camera_centers
from pastel_core.panorama import kernels
from pastel_core.panorama.frame import estimate_world_up, mean_viewing_direction, pano_from_world
from pastel_core.panorama.omega import OmegaChoice, OmegaReading, choose_radius, frame_margins

_F32 = torch.float32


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
    search_radius_m: float  # R of the paper's formula
    omega: OmegaChoice  # the radius used for Omega_R, after relaxation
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


def _depth_chunk(depth_m: np.ndarray, t0: int, t1: int) -> np.ndarray:
    """Frames ``t0:t1`` as a C-contiguous float32 [F, N] array (a view of a memory map when possible)."""
    return np.ascontiguousarray(depth_m[t0:t1], dtype=np.float32).reshape(t1 - t0, -1)


def spherical_centre(
    inputs: PanoramaInputs, near_fraction: float, chunk_points: int, median_stride: int
) -> tuple[Float[Tensor, "3"], float, int]:
    """P^c (mean of each frame's far ``1 - near_fraction`` points), the median
    distance to it over a regular pixel subsample, and the number of valid points."""
    num_frames, height, width = inputs.depth_m.shape
    u_pix, v_pix = np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64)
    inv_K = torch.linalg.inv(inputs.intrinsics)
    world_from_cam_rot = inputs.cam_from_world[:, :3, :3].transpose(1, 2)
    centres = camera_centers(inputs.cam_from_world)
    sub = (torch.arange(0, height, median_stride)[:, None] * width + torch.arange(0, width, median_stride)).reshape(-1)
    pix_sub, sub_np = _homogeneous_pixels(height, width)[sub], sub.numpy()  # [S, 3] float64, the median's pixels
    total = torch.zeros(3, dtype=torch.float64)
    count = num_valid = 0
    samples = []
    for t0, t1 in _frame_chunks(num_frames, height * width, chunk_points):
        depth = _depth_chunk(inputs.depth_m, t0, t1)
        weighted, n_keep, n_valid = kernels.frame_far_sums(depth, u_pix, v_pix, near_fraction)
        num_valid += int(n_valid.sum())
        weighted, n_keep = torch.from_numpy(weighted), torch.from_numpy(n_keep).to(torch.float64)
        sl = slice(t0, t1)
        sums = n_keep[:, None] * centres[sl] + (world_from_cam_rot[sl] @ (inv_K[sl] @ weighted[..., None]))[..., 0]
        total += sums.sum(0)
        count += int(n_keep.sum())
        zs = torch.from_numpy(depth[:, sub_np]).to(torch.float64)  # [F, S]
        rays = pix_sub @ inv_K[sl].transpose(1, 2)  # [F, S, 3], z = 1
        pts = centres[sl, None] + (zs[..., None] * rays) @ world_from_cam_rot[sl].transpose(1, 2)
        samples.append(pts[zs > 0])
    if count == 0:
        raise StageError("no training frame has valid depth (every pixel 0 or moving): cannot place the "
                         "spherical centre")
    centre = total / count
    median = float(torch.cat(samples).sub_(centre).norm(dim=-1).median())
    return centre, median, num_valid


def build_panorama(
    inputs: PanoramaInputs,
    width: int,
    height: int,
    near_fraction: float,
    alpha_rad: float,
    chunk_points: int = 4_000_000,
    median_stride: int = 8,
    omega: OmegaReading = OmegaReading.DEPTH,
    omega_min_frames: int = 1,
) -> PanoramaBuild:
    """The panorama of ``inputs`` at ``width x height`` (see the module docstring; Omega_R and its
    relaxation: ``panorama.omega``)."""
    num_frames, img_h, img_w = inputs.depth_m.shape
    world_up = inputs.world_up if inputs.world_up is not None else estimate_world_up(inputs.cam_from_world)
    world_up = (world_up / world_up.norm()).to(torch.float64)
    centre, median, num_points = spherical_centre(inputs, near_fraction, chunk_points, median_stride)
    search_radius = median * math.tan(alpha_rad / 2)
    margins = frame_margins(inputs.depth_m, inputs.cam_from_world, inputs.intrinsics, centre, omega,
                            max(1, chunk_points // max(1, img_h * img_w)), median_stride)
    choice = choose_radius(margins, search_radius, omega_min_frames, omega)
    pano_T = pano_from_world(centre, world_up, mean_viewing_direction(inputs.cam_from_world))

    # Per frame t: p_in_pano = z * (A_t [u, v, 1]) + b_t.
    rot_pano = pano_T[:3, :3]
    inv_K = torch.linalg.inv(inputs.intrinsics)
    A = (rot_pano @ inputs.cam_from_world[:, :3, :3].transpose(1, 2) @ inv_K).to(_F32)
    cam_centres = camera_centers(inputs.cam_from_world)
    b = ((cam_centres - centre) @ rot_pano.T).to(_F32)  # [T, 3]
    # Omega_R: z >= depth of P^c + R (or |p - P^c| >= R); the floor keeps invalid (zero-depth) pixels out.
    if omega is OmegaReading.DEPTH:
        centre_depth = (inputs.cam_from_world[:, :3, :3] @ centre + inputs.cam_from_world[:, :3, 3])[:, 2]  # [T]
        radius = choice.radius_m if choice.radius_m is not None else -math.inf
        omega_min = (centre_depth + radius).clamp_min(1e-6).to(_F32)
    else:
        omega_min = torch.full((num_frames,), choice.radius_m or 0.0, dtype=_F32)
    num_pix = img_h * img_w
    u_pix, v_pix = np.arange(img_w, dtype=np.float32), np.arange(img_h, dtype=np.float32)
    A_np, b_np, omega_np = A.numpy(), b.numpy(), omega_min.numpy()
    zbuffers = kernels.new_zbuffers(num_frames, height * width)
    row_min = np.empty((num_frames, height), np.int32)
    row_max = np.empty((num_frames, height), np.int32)
    for t0, t1 in _frame_chunks(num_frames, num_pix, chunk_points):
        depth = _depth_chunk(inputs.depth_m, t0, t1)
        rgb = np.ascontiguousarray(inputs.rgb[t0:t1], dtype=np.uint8).reshape(t1 - t0, num_pix, 3)
        kernels.project_frames(depth, rgb, A_np[t0:t1], b_np[t0:t1], omega_np[t0:t1], omega is OmegaReading.DISTANCE,
                               u_pix, v_pix, width, height, zbuffers, row_min[t0:t1], row_max[t0:t1], t0)
    rgb_pano = np.empty((height, width, 3), np.uint8)
    distance = np.empty((height, width), np.float32)
    frame_count = np.empty((height, width), np.uint16)
    kernels.merge_blocks(zbuffers, rgb_pano.reshape(-1, 3), distance.reshape(-1), frame_count.reshape(-1))
    del zbuffers

    # M_t hulls from each frame's per-row extreme columns (module docstring).
    hull_buf = np.empty((num_frames, 2 * height, 2), np.int32)
    hull_sizes = np.empty(num_frames, np.int64)
    kernels.row_extreme_hulls(row_min, row_max, hull_buf, hull_sizes)
    hull_uv = np.concatenate([hull_buf[t, :n] for t, n in enumerate(hull_sizes)]) if num_frames else hull_buf[:0, 0]
    spans = [int(np.ptp(hull_buf[t, :n, 0])) for t, n in enumerate(hull_sizes) if n > 0]
    spanning_half = sum(span > width // 2 for span in spans)

    solid = pixel_solid_angles(width, height)
    observed_fraction = float(solid[torch.from_numpy(distance > 0)].sum() / (4 * math.pi))
    offsets = np.concatenate([[0], np.cumsum(hull_sizes)])
    return PanoramaBuild(
        centre_in_world=centre, world_up=world_up, pano_from_world=pano_T,
        rgb=rgb_pano, distance_m=distance, frame_count=frame_count,
        hull_uv=hull_uv, hull_offsets=offsets.astype(np.int64), median_distance_m=median,
        search_radius_m=search_radius, omega=choice, num_points=num_points, observed_fraction=observed_fraction,
        frames_spanning_half_width=spanning_half,
    )
