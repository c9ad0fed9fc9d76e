"""Converters from foreign camera conventions, used only at the IO boundary.

Each returns pastel's ``cam_from_world`` (OpenCV axes, 4x4 float64) or ``K``
with pixel centres at integer coordinates (``conventions``). One function per
foreign convention; each is pinned to a known value in
``tests/geometry/test_convert.py``.
"""

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.conventions import OPENGL_FROM_OPENCV_DIAG
from pastel_core.geometry.se3 import check_rotation, make_transform, quat_to_rotmat, se3_inverse

_F64 = torch.float64


def _flip_cam_axes(world_from_cam: Tensor) -> Tensor:
    """Right-multiply by diag(1, -1, -1, 1): OpenGL <-> OpenCV camera axes."""
    flip = torch.tensor([*OPENGL_FROM_OPENCV_DIAG, 1.0], dtype=world_from_cam.dtype, device=world_from_cam.device)
    return world_from_cam * flip  # scales columns 1 and 2


def cam_from_world_from_nerfies(
    orientation: Float[Tensor, "3 3"], position: Float[Tensor, "3"]
) -> Float[Tensor, "4 4"]:
    """Nerfies/DyCheck camera JSON: ``orientation`` is the world-to-camera
    rotation (rows are camera axes in world, OpenCV), ``position`` the centre.

    ``cam_from_world = [R | -R position]`` (dycheck ``Camera.translation``).
    """
    rot = orientation.to(_F64)
    check_rotation(rot, atol=1e-4, what="DyCheck camera orientation")
    return make_transform(rot, -(rot @ position.to(_F64)))


def intrinsics_from_nerfies(
    focal_length: float,
    principal_point: tuple[float, float],
    skew: float = 0.0,
    pixel_aspect_ratio: float = 1.0,
) -> Float[Tensor, "3 3"]:
    """DyCheck intrinsics. DyCheck shoots rays at ``(j + 0.5, i + 0.5)``
    (``use_center=True``), so its principal point is in a corner-origin frame:
    pastel's is 0.5 px smaller on both axes."""
    return intrinsics_matrix(
        focal_length,
        focal_length * pixel_aspect_ratio,
        principal_point[0] - 0.5,
        principal_point[1] - 0.5,
        skew,
    )


def cam_from_world_from_opengl(world_from_cam_gl: Float[Tensor, "*B 4 4"]) -> Float[Tensor, "*B 4 4"]:
    """NeRF ``transforms.json`` / Blender / Record3D: a camera-to-world matrix
    with OpenGL camera axes (+y up, looking along -z)."""
    world_from_cam_gl = world_from_cam_gl.to(_F64)
    check_rotation(world_from_cam_gl[..., :3, :3], atol=1e-4, what="OpenGL camera-to-world rotation")
    return se3_inverse(_flip_cam_axes(world_from_cam_gl))


def intrinsics_from_nerf_transforms(
    width: int, height: int, camera_angle_x: float | None = None, fl_x: float | None = None,
    fl_y: float | None = None, cx: float | None = None, cy: float | None = None,
) -> Float[Tensor, "3 3"]:
    """Intrinsics of a NeRF ``transforms.json`` (``camera_angle_x`` or
    ``fl_x/fl_y/cx/cy``). NeRF casts rays at ``(j + 0.5, i + 0.5)`` from a
    corner origin when given ``cx``, and centres the principal point at
    ``W / 2`` otherwise; both shift by 0.5 px into pastel's frame."""
    import math

    if fl_x is None:
        if camera_angle_x is None:
            raise ValueError("transforms.json needs camera_angle_x or fl_x")
        fl_x = 0.5 * width / math.tan(0.5 * camera_angle_x)
    fl_y = fl_x if fl_y is None else fl_y
    cx = width / 2.0 if cx is None else cx
    cy = height / 2.0 if cy is None else cy
    return intrinsics_matrix(fl_x, fl_y, cx - 0.5, cy - 0.5)


def cam_from_world_from_colmap(
    qvec_wxyz: Float[Tensor, "4"], tvec: Float[Tensor, "3"]
) -> Float[Tensor, "4 4"]:
    """COLMAP ``images.txt`` (QW QX QY QZ TX TY TZ): already world-to-camera
    with OpenCV axes; only the representation changes."""
    return make_transform(quat_to_rotmat(qvec_wxyz.to(_F64)), tvec.to(_F64))


def intrinsics_from_colmap(fx: float, fy: float, cx: float, cy: float) -> Float[Tensor, "3 3"]:
    """COLMAP puts pixel centres at +0.5 (corner origin); pastel at 0."""
    return intrinsics_matrix(fx, fy, cx - 0.5, cy - 0.5)


def cam_from_world_from_kubric(
    quat_wxyz: Float[Tensor, "*B 4"], position: Float[Tensor, "*B 3"]
) -> Float[Tensor, "*B 4 4"]:
    """Kubric metadata: Blender camera-to-world as a (w, x, y, z) quaternion
    (pyquaternion) and a position; Blender cameras use OpenGL axes."""
    rot = quat_to_rotmat(quat_wxyz.to(_F64))
    return cam_from_world_from_opengl(make_transform(rot, position.to(_F64)))


def intrinsics_from_kubric(K_normalized: Float[Tensor, "3 3"], width: int, height: int) -> Float[Tensor, "3 3"]:
    """Kubric's normalised K (row 0 / W, row 1 / H, with sign flips): take the
    absolute value, scale rows to pixels (corner origin), shift by 0.5 px."""
    k = K_normalized.to(_F64).abs()
    return intrinsics_matrix(float(k[0, 0]) * width, float(k[1, 1]) * height,
                            float(k[0, 2]) * width - 0.5, float(k[1, 2]) * height - 0.5)
