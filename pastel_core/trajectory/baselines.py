"""The Cartesian baselines of the paper's ablation (Table 4), planned with
the same step size, number of trajectories and source schedule as PASTEL so
that only the planning differs.

* ``linear`` ("w/o panorama"): from the first frame's camera, straight lines
  in its image plane, one per direction d_m (panorama +u is the viewer's
  left, -x in OpenCV camera axes; +v is down, +y), orientation kept.
* ``cartesian-topk``: 100 random trajectories (a random input frame, a random
  3D direction, the camera looking at P^c at the end) ranked by the coverage
  they add; the top M are kept.

Both move the camera by the chord ``2 r sin(alpha / 2)`` that PASTEL's novel
camera moves at distance r from P^c.
"""

import math

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.geometry.se3 import camera_centers, look_at, make_transform
from pastel_core.trajectory.config import SourceSchedule
from pastel_core.trajectory.plan import (
    PanoramaGeometry,
    PlannedTrajectory,
    camera_frames,
    directions,
    interpolate_trajectory,
    source_schedule,
)


def _chord(cam_centre: Tensor, geo: PanoramaGeometry) -> float:
    return 2.0 * float((cam_centre - geo.centre_in_world).norm()) * math.sin(geo.alpha_rad / 2)


def plan_linear(
    cam_from_world: Float[Tensor, "T 4 4"], geo: PanoramaGeometry, num_directions: int, num_steps: int,
    schedule: SourceSchedule,
) -> list[PlannedTrajectory]:
    rot0 = cam_from_world[0, :3, :3]
    centre0 = camera_centers(cam_from_world[0])
    step = _chord(centre0, geo)
    theta = torch.linspace(0.0, 1.0, num_steps, dtype=torch.float64)
    frames = source_schedule(len(cam_from_world), num_steps, schedule, 0)
    out = []
    for d in directions(num_directions):
        move_in_cam = torch.tensor([-float(d[0]), float(d[1]), 0.0], dtype=torch.float64)
        centres = centre0 + theta[:, None] * step * (rot0.T @ move_in_cam)
        poses = make_transform(rot0.expand(num_steps, 3, 3), -(rot0 @ centres[..., None])[..., 0])
        out.append(PlannedTrajectory((float(d[0]), float(d[1])), None, poses, frames, 0))
    return out


def random_cartesian(
    cam_from_world: Float[Tensor, "T 4 4"], geo: PanoramaGeometry, num: int, num_steps: int,
    schedule: SourceSchedule, seed: int,
) -> list[PlannedTrajectory]:
    """The candidates of ``cartesian-topk`` (ranking happens with coverage)."""
    gen = torch.Generator().manual_seed(seed)
    num_frames = len(cam_from_world)
    out = []
    for _ in range(num):
        t = int(torch.randint(num_frames, (1,), generator=gen))
        direction = torch.randn(3, generator=gen, dtype=torch.float64)
        direction = direction / direction.norm()
        centre_t = camera_centers(cam_from_world[t])
        target = look_at(centre_t + _chord(centre_t, geo) * direction, geo.centre_in_world, geo.world_up)
        frames = source_schedule(num_frames, num_steps, schedule, t)
        poses = interpolate_trajectory(cam_from_world, target, camera_frames(frames, schedule, t))
        out.append(PlannedTrajectory((math.nan, math.nan), t, poses, frames, t))
    return out
