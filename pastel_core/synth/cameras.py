"""Camera rig of a synthetic capture: a handheld-like training arc, two
static validation cameras outside the arc and static "beyond" cameras that
look at parts of the room no training frame saw.

Poses are ``cam_from_world`` (OpenCV axes, float64); intrinsics ``K`` use
pastel's pixel-centre origin (``conventions``). Azimuths are angles in the
world xz plane: direction ``(cos a, 0, sin a)`` from the look-at point.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float, Int
from torch import Tensor

from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.conventions import SYNTH_WORLD_UP
from pastel_core.geometry.se3 import axis_angle_to_rotmat, look_at, make_transform
from pastel_core.synth.config import SynthConfig

_F64 = torch.float64
#: Jitter frequencies in cycles per clip, and their relative weights.
_JITTER_CYCLES = (1.0, 2.3, 3.7)
_JITTER_WEIGHTS = (0.6, 0.3, 0.15)


@dataclass(frozen=True)
class CameraRig:
    """All cameras of a scene; they share ``K`` and the image size."""

    K: Float[Tensor, "3 3"]  # 1x, pixel-centre origin
    width_px: int
    height_px: int
    train_cam_from_world: Float[Tensor, "T 4 4"]  # camera 0, one per time step
    val_cam_from_world: Float[Tensor, "2 4 4"]  # cameras 1 and 2
    beyond_cam_from_world: Float[Tensor, "B 4 4"]  # cameras 3, 4, ...
    train_time_ids: Int[Tensor, " T"]
    val_time_ids: Int[Tensor, " V"]
    beyond_time_ids: Int[Tensor, " U"]
    arc_deg: float
    radius_m: float


def _jitter(rng: np.random.Generator, u: Float[Tensor, " T"], amplitude: float, dims: int) -> Float[Tensor, "T D"]:
    """Smooth jitter: per dimension a sum of low-frequency sinusoids with seeded phases."""
    phases = torch.tensor(rng.uniform(0.0, 2.0 * math.pi, (len(_JITTER_CYCLES), dims)), dtype=_F64)
    out = torch.zeros(len(u), dims, dtype=_F64)
    for k, (cycles, weight) in enumerate(zip(_JITTER_CYCLES, _JITTER_WEIGHTS, strict=True)):
        out += weight * torch.sin(2.0 * math.pi * cycles * u[:, None] + phases[k])
    return amplitude * out


def _on_circle(
    lookat: Float[Tensor, "3"], azimuth: Float[Tensor, " T"], radius_m: float, height_m: float
) -> Float[Tensor, "T 3"]:
    eye = torch.stack(
        [
            lookat[0] + radius_m * torch.cos(azimuth),
            torch.full_like(azimuth, height_m),
            lookat[2] + radius_m * torch.sin(azimuth),
        ],
        dim=-1,
    )
    return eye


def build_rig(
    rng: np.random.Generator,
    cfg: SynthConfig,
    lookat_m: tuple[float, float, float],
    azimuth_rad: float,
) -> CameraRig:
    """Draw the training arc (centred on ``azimuth_rad``), val and beyond cameras."""
    width, height = cfg.width_px, cfg.height_px
    focal = cfg.focal_over_width * width
    cx = (width - 1) / 2.0 + float(rng.uniform(-0.01, 0.01)) * width
    cy = (height - 1) / 2.0 + float(rng.uniform(-0.01, 0.01)) * height
    K = intrinsics_matrix(focal, focal, cx, cy)
    up = torch.tensor(SYNTH_WORLD_UP, dtype=_F64)
    lookat = torch.tensor(lookat_m, dtype=_F64)
    num = cfg.num_train_frames
    radius = float(rng.uniform(*cfg.camera_radius_m))
    cam_height = float(rng.uniform(*cfg.camera_height_m))
    arc = math.radians(float(rng.uniform(*cfg.arc_deg)))
    direction = float(rng.choice([-1.0, 1.0]))

    # Training arc, then handheld jitter of the eye, the look-at target and the roll.
    u = torch.linspace(0.0, 1.0, num, dtype=_F64)
    azimuth = azimuth_rad + direction * arc * (u - 0.5)
    eyes = _on_circle(lookat, azimuth, radius, cam_height) + _jitter(rng, u, cfg.jitter_position_m, 3)
    targets = lookat + _jitter(rng, u, cfg.jitter_look_m, 3)
    train = look_at(eyes, targets, up.expand(num, 3))
    roll = _jitter(rng, u, math.radians(cfg.jitter_roll_deg), 1)  # [T, 1]
    roll_axis_angle = torch.cat([torch.zeros(num, 2, dtype=_F64), roll], dim=-1)  # about the optical axis
    train = make_transform(axis_angle_to_rotmat(roll_axis_angle), torch.zeros(num, 3, dtype=_F64)) @ train

    # Validation: static, same look-at, outside both ends of the arc.
    offsets = [math.radians(float(rng.uniform(*cfg.val_offset_deg))) for _ in range(2)]
    val_azimuth = torch.tensor([azimuth_rad - 0.5 * arc - offsets[0], azimuth_rad + 0.5 * arc + offsets[1]], dtype=_F64)
    val_heights = [cam_height + float(rng.uniform(-0.1, 0.1)) for _ in range(2)]
    val_eyes = torch.cat([_on_circle(lookat, val_azimuth[i : i + 1], radius, val_heights[i]) for i in range(2)])
    val = look_at(val_eyes, lookat.expand(2, 3), up.expand(2, 3))

    # Beyond: from near the arc, yawed far away from the look-at direction.
    beyond = []
    for k in range(cfg.num_beyond_cameras):
        az = torch.tensor([azimuth_rad + float(rng.uniform(-0.5, 0.5)) * arc], dtype=_F64)
        eye = _on_circle(lookat, az, radius * float(rng.uniform(0.55, 0.75)), cam_height)[0]
        sign = 1.0 if k % 2 == 0 else -1.0
        yaw = sign * math.radians(float(rng.uniform(*cfg.beyond_yaw_deg)))
        to_lookat = lookat - eye
        to_lookat[1] = 0.0
        yaw_rot = axis_angle_to_rotmat(up * yaw)
        forward = yaw_rot @ (to_lookat / to_lookat.norm())
        target = eye + 2.0 * forward - torch.tensor([0.0, float(rng.uniform(0.2, 0.5)), 0.0], dtype=_F64)
        beyond.append(look_at(eye, target, up))

    train_ids = torch.arange(num)
    beyond_ids = torch.unique(torch.linspace(0, num - 1, cfg.num_beyond_times).round().long())
    return CameraRig(
        K=K,
        width_px=width,
        height_px=height,
        train_cam_from_world=train,
        val_cam_from_world=val,
        beyond_cam_from_world=torch.stack(beyond),
        train_time_ids=train_ids,
        val_time_ids=train_ids[:: cfg.val_time_stride].clone(),
        beyond_time_ids=beyond_ids,
        arc_deg=math.degrees(arc),
        radius_m=radius,
    )
