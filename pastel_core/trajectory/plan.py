"""PASTEL's trajectory planner in panorama space (paper, Sec. 3.2).

1. Directions ``d_m = (cos(2 pi m / M), sin(2 pi m / M))``, m = 1..M, in
   panorama pixel space (u right, v down).
2. Start camera ``c_m = argmax_t max_{j in Omega_R} ((u_j - W/2) d_u + (v_j - H/2) d_v)``
   over pixel centres; the inner maximum is taken over the hull of M_t (the
   panorama stage stores it; Omega_R is defined there). Ties go to the
   earliest frame.
3. Expansion: the start camera looks through the spherical centre at the
   panorama point ``-(C - P^c)``. That view point moves by the angular step
   alpha (the paper calls alpha "the angular step of trajectory expansion")
   along d_m: ``theta += alpha d_u``, ``phi -= alpha d_v`` (v grows downwards).
   On a [H, 2H] panorama this is a step of ``alpha W / 2 pi`` pixels along d_m;
   on the paper's 2048 x 2048 panorama, whose pixels span twice the angle
   horizontally that they span vertically, a fixed pixel step would move
   vertical views by only alpha / 2 (measured: that reading loses to the
   linear baseline on coverage). The novel camera sits
   at the start camera's distance from P^c, opposite the moved view point,
   and looks at P^c with the world up: its view has moved by alpha along d_m,
   beyond the edge of what the start camera saw.
4. Eq. 7: step l = 0..L-1 shows source frame ``t_l`` and its camera
   interpolates between an input camera and the novel camera with
   ``theta_l = l / (L - 1)``: SLERP of the rotation, linear in the camera
   centre (the paper's ``t`` read as position). Two readings of which input
   camera (``SourceSchedule``):
   * ``video``: frame t_l's own camera, ``t_l = round(l (T - 1) / (L - 1))``:
     the whole video plays once from frame 0, and every trajectory starts at
     frame 0's camera.
   * ``from-start``: c_m's camera ("the trajectory begins at the edge of the
     visible region"); the video plays from c_m's time at the same rate,
     ``c_m + round(l (T - 1) / (L - 1))``, and back from the last frame
     (reflected), so consecutive steps stay one frame step apart.
   * ``start``: c_m's camera and always frame c_m (time frozen).
   Step 0 is an input camera (its warp is the input frame itself under
   ``video`` and ``start``); the last step is the novel camera.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import StageError
from pastel_core.geometry.equirect import angles_from_points, directions_from_angles
from pastel_core.geometry.se3 import camera_centers, interpolate_cam_from_world, look_at, transform_points
from pastel_core.trajectory.config import SourceSchedule

_F64 = torch.float64
_MAX_LATITUDE = math.pi / 2 - 1e-3


@dataclass(frozen=True)
class PanoramaGeometry:
    """What the planner needs from the panorama stage."""

    centre_in_world: Float[Tensor, "3"]
    pano_from_world: Float[Tensor, "4 4"]
    world_up: Float[Tensor, "3"]
    width: int
    height: int
    alpha_rad: float
    median_distance_m: float
    hulls: list[np.ndarray]  # per frame [K, 2] int32 (col, row); empty when the frame has no Omega_R point


@dataclass(frozen=True)
class PlannedTrajectory:
    direction_uv: tuple[float, float]
    start_frame: int | None  # c_m (None for baselines without one)
    cam_from_world: Float[Tensor, "L 4 4"]
    source_frames: tuple[int, ...]  # t_l
    intrinsics_frame: int  # the input frame whose intrinsics the novel views use


def directions(num: int) -> Float[Tensor, "M 2"]:
    """``d_m`` for m = 1..M (paper, Eq. 4)."""
    angle = 2 * math.pi * torch.arange(1, num + 1, dtype=_F64) / num
    return torch.stack([torch.cos(angle), torch.sin(angle)], -1)


def start_frame(hulls: list[np.ndarray], direction_uv: Float[Tensor, "2"], width: int, height: int) -> int:
    """``c_m`` (paper, Eq. 6) from the hulls of M_t; pixel centres at +0.5."""
    best_t, best = -1, -math.inf
    d = direction_uv.numpy()
    for t, hull in enumerate(hulls):
        if len(hull) == 0:
            continue
        score = float((((hull[:, 0] + 0.5) - width / 2) * d[0] + ((hull[:, 1] + 0.5) - height / 2) * d[1]).max())
        if score > best:
            best_t, best = t, score
    if best_t < 0:
        raise StageError("no training frame has points in the valid region Omega_R of the panorama: cannot "
                         "choose a start camera (see panorama.omega and docs/panorama-and-trajectories.md)")
    return best_t


def novel_camera(
    start_cam_from_world: Float[Tensor, "4 4"], geo: PanoramaGeometry, direction_uv: Float[Tensor, "2"]
) -> Float[Tensor, "4 4"]:
    """The novel camera of a start camera expanded along ``direction_uv`` (step 3)."""
    centre = geo.centre_in_world
    cam_centre = camera_centers(start_cam_from_world)
    radius = (cam_centre - centre).norm()
    view_in_pano = transform_points(geo.pano_from_world, (2 * centre - cam_centre)[None])[0]  # P^c - (C - P^c)
    theta, phi, _ = angles_from_points(view_in_pano)
    theta = theta + geo.alpha_rad * direction_uv[0]
    phi = (phi - geo.alpha_rad * direction_uv[1]).clamp(-_MAX_LATITUDE, _MAX_LATITUDE)
    view_dir_world = geo.pano_from_world[:3, :3].T @ directions_from_angles(theta, phi)
    new_centre = centre - radius * view_dir_world
    return look_at(new_centre, centre, geo.world_up)


def source_schedule(num_frames: int, num_steps: int, schedule: SourceSchedule, start: int) -> tuple[int, ...]:
    """``t_l`` for l = 0..L-1 (step 4)."""
    if schedule is SourceSchedule.START:
        return (start,) * num_steps
    offsets = [int(round(step * (num_frames - 1) / (num_steps - 1))) for step in range(num_steps)]
    if schedule is SourceSchedule.VIDEO:
        return tuple(offsets)
    last = num_frames - 1
    period = max(1, 2 * last)
    return tuple(last - abs(last - (start + o) % period) for o in offsets)  # reflected at the last frame


def camera_frames(frames: tuple[int, ...], schedule: SourceSchedule, start: int) -> tuple[int, ...]:
    """Whose camera each step interpolates from (step 4): frame t_l's (``video``) or c_m's."""
    return frames if schedule is SourceSchedule.VIDEO else (start,) * len(frames)


def interpolate_trajectory(
    cam_from_world: Float[Tensor, "T 4 4"], target: Float[Tensor, "4 4"], frames: tuple[int, ...], align: bool = True,
) -> Float[Tensor, "L 4 4"]:
    """Eq. 7: step l between frame t_l's camera and the target, theta_l = l / (L - 1).

    ``align=False`` is the ablation without trajectory alignment: theta_l = 1, every step is the target camera,
    an abrupt jump away from the video's viewpoint.
    """
    theta = torch.linspace(0.0, 1.0, len(frames), dtype=_F64) if align else torch.ones(len(frames), dtype=_F64)
    return interpolate_cam_from_world(cam_from_world[list(frames)], target, theta)


def plan_panorama(
    cam_from_world: Float[Tensor, "T 4 4"], geo: PanoramaGeometry, num_directions: int, num_steps: int,
    schedule: SourceSchedule, align: bool = True,
) -> list[PlannedTrajectory]:
    """PASTEL's M trajectories (``align``: see ``interpolate_trajectory``)."""
    out = []
    for d in directions(num_directions):
        c_m = start_frame(geo.hulls, d, geo.width, geo.height)
        target = novel_camera(cam_from_world[c_m], geo, d)
        frames = source_schedule(len(cam_from_world), num_steps, schedule, c_m)
        poses = interpolate_trajectory(cam_from_world, target, camera_frames(frames, schedule, c_m), align)
        out.append(PlannedTrajectory((float(d[0]), float(d[1])), c_m, poses, frames, c_m))
    return out
