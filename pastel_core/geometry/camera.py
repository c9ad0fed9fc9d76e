"""Pinhole cameras: intrinsics, image-factor scaling, projection, back-projection.

Pixel (0, 0) is the centre of the top-left pixel and depth is z-depth
(``conventions``). ``K`` is ``[..., 3, 3]``; images are ``[H, W]``.
"""

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import ShapeError


def intrinsics_matrix(
    fx: int | float, fy: int | float, cx: int | float, cy: int | float, skew: int | float = 0.0,
    dtype: torch.dtype = torch.float64,
) -> Float[Tensor, "3 3"]:
    """``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` in pixels, centre-of-pixel origin."""
    return torch.tensor([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=dtype)


def scale_intrinsics(K: Float[Tensor, "*B 3 3"], factor: int | float) -> Float[Tensor, "*B 3 3"]:
    """Intrinsics of the image downscaled by ``factor`` (2 means half size).

    Focal lengths and skew divide by ``factor``; the principal point follows
    the pixel-centre convention, ``c' = (c + 0.5) / factor - 0.5``.

    >>> scale_intrinsics(intrinsics_matrix(100., 100., 49.5, 29.5), 2.0)[0].tolist()
    [50.0, 0.0, 24.5]
    """
    if factor <= 0:
        raise ValueError(f"factor={factor} but expected > 0")
    out = K.clone()
    out[..., 0, :] = K[..., 0, :] / factor
    out[..., 1, :] = K[..., 1, :] / factor
    out[..., 0, 2] = (K[..., 0, 2] + 0.5) / factor - 0.5
    out[..., 1, 2] = (K[..., 1, 2] + 0.5) / factor - 0.5
    return out


def scaled_image_size(width: int, height: int, factor: int | float) -> tuple[int, int]:
    """Image size after downscaling by ``factor``, rounded as DyCheck does."""
    return int(round(width / factor)), int(round(height / factor))


def pixel_grid(height: int, width: int, dtype: torch.dtype = torch.float32, device=None) -> Float[Tensor, "H W 2"]:
    """Pixel-centre coordinates ``(u, v)`` = ``(column, row)`` of an image."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device),
        torch.arange(width, dtype=dtype, device=device),
        indexing="ij",
    )
    return torch.stack([u, v], dim=-1)


def project(
    points_in_cam: Float[Tensor, "*#B N 3"], K: Float[Tensor, "*#B 3 3"], eps: float = 1e-12
) -> tuple[Float[Tensor, "*B N 2"], Float[Tensor, "*B N"]]:
    """Project camera-frame points; returns pixel ``uv`` and z-depth.

    Points with ``z <= eps`` get ``uv = NaN`` (behind or on the camera plane).
    """
    if points_in_cam.shape[-1] != 3:
        raise ShapeError("points_in_cam", tuple(points_in_cam.shape), "(..., N, 3)")
    z = points_in_cam[..., 2]
    safe_z = torch.where(z > eps, z, torch.ones_like(z))
    xy1 = points_in_cam / safe_z[..., None]
    uvw = (K[..., None, :, :] @ xy1[..., None])[..., 0]  # [*B, N, 3]
    uv = uvw[..., :2]
    uv = torch.where((z > eps)[..., None], uv, torch.full_like(uv, float("nan")))
    return uv, z


def unproject(
    uv: Float[Tensor, "*#B N 2"], depth_m: Float[Tensor, "*#B N"], K: Float[Tensor, "*#B 3 3"]
) -> Float[Tensor, "*B N 3"]:
    """Camera-frame points at pixels ``uv`` with z-depth ``depth_m``."""
    ones = torch.ones_like(uv[..., :1])
    uv1 = torch.cat([uv, ones], dim=-1)
    rays_in_cam = (torch.linalg.inv(K)[..., None, :, :] @ uv1[..., None])[..., 0]  # z = 1
    return rays_in_cam * depth_m[..., None]


def ray_directions(K: Float[Tensor, "3 3"], height: int, width: int) -> Float[Tensor, "H W 3"]:
    """Camera-frame ray directions through pixel centres, scaled to z = 1."""
    uv = pixel_grid(height, width, dtype=K.dtype, device=K.device).reshape(-1, 2)
    return unproject(uv, torch.ones(uv.shape[0], dtype=K.dtype, device=K.device), K).reshape(height, width, 3)


def backproject_depth(
    depth_m: Float[Tensor, "*B H W"], K: Float[Tensor, "*B 3 3"], world_from_cam: Float[Tensor, "*B 4 4"]
) -> Float[Tensor, "*B H W 3"]:
    """Lift z-depth maps to world points; NaN where ``depth_m == 0``.

    Raises:
        ValueError: if ``depth_m`` has negative or non-finite values.
    """
    if depth_m.dim() < 2:
        raise ShapeError("depth_m", tuple(depth_m.shape), "(..., H, W)")
    if not torch.isfinite(depth_m).all() or (depth_m < 0).any():
        raise ValueError("depth_m has negative or non-finite values; 0 marks invalid pixels")
    height, width = depth_m.shape[-2:]
    dtype = world_from_cam.dtype
    uv = pixel_grid(height, width, dtype=dtype, device=depth_m.device).reshape(-1, 2)
    uv1 = torch.cat([uv, torch.ones_like(uv[:, :1])], dim=-1)  # [H*W, 3]
    inv_K = torch.linalg.inv(K.to(dtype))[..., None, :, :]  # [*B, 1, 3, 3]
    rays_in_cam = (inv_K @ uv1[..., None])[..., 0].reshape(*K.shape[:-2], height, width, 3)
    points_in_cam = rays_in_cam * depth_m.to(dtype)[..., None]  # [*B, H, W, 3]
    rot = world_from_cam[..., None, None, :3, :3]
    points_in_world = (rot @ points_in_cam[..., None])[..., 0] + world_from_cam[..., None, None, :3, 3]
    return torch.where((depth_m > 0)[..., None], points_in_world, torch.full_like(points_in_world, float("nan")))


def z_depth_from_ray_length(
    ray_length_m: Float[Tensor, "*B H W"], K: Float[Tensor, "3 3"]
) -> Float[Tensor, "*B H W"]:
    """Convert distance-to-camera-centre depth (Kubric's "ball" depth) to z-depth."""
    height, width = ray_length_m.shape[-2:]
    rays = ray_directions(K.to(torch.float64), height, width)  # z = 1
    return (ray_length_m.to(torch.float64) / rays.norm(dim=-1)).to(ray_length_m.dtype)
