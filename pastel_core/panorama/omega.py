"""The valid region Omega_R of the start-camera search (paper, Eq. 6), and the
search radius actually used when the scene leaves the region empty.

Two readings of "the set of points satisfying the depth constraint R":

* ``depth``: frame t's points at least R beyond the spherical centre's depth
  in that frame, ``z >= z_t(P^c) + R``: the background behind P^c.
* ``distance``: points at least R from the centre, ``|p - P^c| >= R`` (the
  Euclidean distance the paper defines R with).

Relaxation. In a room seen from near one wall, or a table-top against a wall,
P^c lands less than R in front of the back wall: under the ``depth`` reading
no point of any frame lies in Omega_R, and Eq. 6 has nothing to maximise
over. The radius is then relaxed in steps, ``R, R/2, R/4, R/8, 0``, and at
last dropped (every valid point counts), until at least ``min_frames``
frames have a point in the region (clearing the radius by 0.1 mm). Which
radius was used, and why, goes into
the panorama's manifest and the report page.

Which frames have a point in the region is decided before the projection
pass, from each frame's largest margin: under ``depth`` its largest depth
minus ``z_t(P^c)`` (exact), under ``distance`` the largest distance to P^c
over a regular pixel subsample (every ``stride``-th row and column: a lower
bound, so a frame is never counted that has no such point).
"""

import enum
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.geometry.se3 import camera_centers

#: The relaxation steps, as fractions of R; after the last, the constraint is dropped.
RELAXATION = (1.0, 0.5, 0.25, 0.125, 0.0)
#: A frame counts when its margin clears the radius by this much: the projection pass tests float32 depths, so
#: a margin equal to the radius could be counted here and miss there, leaving no frame to start from.
_SLACK_M = 1e-4


class OmegaReading(enum.StrEnum):
    DEPTH = "depth"
    DISTANCE = "distance"


@dataclass(frozen=True)
class OmegaChoice:
    radius_m: float | None  # the radius used; None: no constraint (every valid point)
    frames: int  # frames with a point in the region
    relaxed: str | None  # why the radius is smaller than R; None when it is R


def frame_margins(depth_m: np.ndarray, cam_from_world: Float[Tensor, "T 4 4"], intrinsics: Float[Tensor, "T 3 3"],
                  centre: Float[Tensor, "3"], reading: OmegaReading, chunk_frames: int, stride: int) -> np.ndarray:
    """Per frame, the largest R for which it has a point in Omega_R (``-inf`` without valid depth)."""
    num_frames, height, width = depth_m.shape
    out = np.full(num_frames, -np.inf)
    centre_depth = (cam_from_world[:, :3, :3] @ centre + cam_from_world[:, :3, 3])[:, 2].numpy()
    rows, cols = np.arange(0, height, stride), np.arange(0, width, stride)
    grid_v, grid_u = np.meshgrid(rows.astype(np.float64), cols.astype(np.float64), indexing="ij")
    pix = torch.from_numpy(np.stack([grid_u, grid_v, np.ones_like(grid_u)], -1).reshape(-1, 3))
    for t0 in range(0, num_frames, chunk_frames):
        t1 = min(num_frames, t0 + chunk_frames)
        if reading is OmegaReading.DEPTH:
            chunk = np.asarray(depth_m[t0:t1], dtype=np.float32).reshape(t1 - t0, -1)
            far = np.fmax.reduce(chunk, axis=1)  # NaN (invalid) ignored; 0 or NaN: no valid pixel
            out[t0:t1] = np.where(far > 0, far - centre_depth[t0:t1], -np.inf)
            continue
        z = torch.from_numpy(np.asarray(depth_m[t0:t1, rows][:, :, cols], dtype=np.float64).reshape(t1 - t0, -1))
        rays = pix @ torch.linalg.inv(intrinsics[t0:t1]).transpose(1, 2)  # [F, S, 3], z = 1
        rot_t = cam_from_world[t0:t1, :3, :3]
        points = camera_centers(cam_from_world[t0:t1])[:, None] + (z[..., None] * rays) @ rot_t
        dist = torch.where(z > 0, (points - centre).norm(dim=-1), torch.tensor(-np.inf, dtype=torch.float64))
        out[t0:t1] = dist.max(1).values.numpy()
    return out


def choose_radius(margins: np.ndarray, radius_m: float, min_frames: int, reading: OmegaReading) -> OmegaChoice:
    """The first step of ``RELAXATION`` at which ``min_frames`` frames (or all with valid depth, if fewer)
    have a point in Omega_R."""
    need = min(min_frames, int(np.isfinite(margins).sum()))
    what = "behind the centre's depth" if reading is OmegaReading.DEPTH else "from the centre"
    for fraction in RELAXATION:
        radius = radius_m * fraction
        frames = int((margins >= radius + _SLACK_M).sum())
        if frames >= need:
            if fraction == 1.0:
                return OmegaChoice(radius, frames, None)
            full = int((margins >= radius_m + _SLACK_M).sum())
            return OmegaChoice(radius, frames, f"{full} of {len(margins)} frames have a point R = {radius_m:.3f} m "
                                               f"{what} (at least {need} needed): relaxed to {fraction:g} R")
    frames = int(np.isfinite(margins).sum())
    return OmegaChoice(None, frames, f"no frame has a point {what} even at R = 0: every valid point counts")
