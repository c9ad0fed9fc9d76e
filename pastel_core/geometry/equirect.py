"""Equirectangular (longitude-latitude) projection about a centre.

Frame: the panorama frame has +z along the world up and its origin at the
spherical centre P^c (``conventions``). Longitude ``theta = atan2(y, x)`` in
``[-pi, pi)``, latitude ``phi = atan2(z, hypot(x, y))`` in ``[-pi/2, pi/2]``;
pixels ``u = (theta / 2pi + 0.5) W``, ``v = (0.5 - phi / pi) H`` (paper, Sec.
3.1, with continuous coordinates: pixel ``(i, j)`` covers ``[j, j + 1) x [i, i + 1)``
and its centre is at ``(j + 0.5, i + 0.5)``). ``theta`` grows counter-clockwise
about up, so ``u`` grows to the left of a viewer looking along +x.
"""

import math

import torch
from jaxtyping import Float
from torch import Tensor


def angles_from_points(points_in_pano: Float[Tensor, "*B 3"]) -> tuple[Tensor, Tensor, Tensor]:
    """``(theta_rad, phi_rad, distance)`` of points in the panorama frame."""
    x, y, z = points_in_pano.unbind(-1)
    rho = torch.hypot(x, y)
    return torch.atan2(y, x), torch.atan2(z, rho), torch.hypot(rho, z)


def uv_from_angles(theta_rad: Tensor, phi_rad: Tensor, width: int, height: int) -> tuple[Tensor, Tensor]:
    """Continuous panorama coordinates ``(u, v)`` of angles (paper, Eq. 3)."""
    return (theta_rad / (2 * math.pi) + 0.5) * width, (0.5 - phi_rad / math.pi) * height


def angles_from_uv(u: Tensor, v: Tensor, width: int, height: int) -> tuple[Tensor, Tensor]:
    """Inverse of ``uv_from_angles``."""
    return (u / width - 0.5) * 2 * math.pi, (0.5 - v / height) * math.pi


def directions_from_angles(theta_rad: Tensor, phi_rad: Tensor) -> Float[Tensor, "*B 3"]:
    """Unit vectors in the panorama frame."""
    cos_phi = torch.cos(phi_rad)
    return torch.stack([cos_phi * torch.cos(theta_rad), cos_phi * torch.sin(theta_rad), torch.sin(phi_rad)], -1)


def pixel_index(u: Tensor, v: Tensor, width: int, height: int) -> Tensor:
    """Flat index ``row * W + col`` of the pixel containing ``(u, v)``; u wraps,
    v clamps (``phi = -pi/2`` lands in the last row)."""
    col = torch.floor(u).long().remainder_(width)
    row = torch.floor(v).long().clamp_(0, height - 1)
    return row * width + col


def pixel_center_directions(width: int, height: int, dtype=torch.float64) -> Float[Tensor, "H W 3"]:
    """Unit direction of each panorama pixel centre."""
    v, u = torch.meshgrid(torch.arange(height, dtype=dtype) + 0.5, torch.arange(width, dtype=dtype) + 0.5,
                          indexing="ij")
    theta, phi = angles_from_uv(u, v, width, height)
    return directions_from_angles(theta, phi)


def pixel_solid_angles(width: int, height: int, dtype=torch.float64) -> Float[Tensor, "H W"]:
    """Solid angle of each panorama pixel in steradians (sums to 4 pi)."""
    edges = (0.5 - torch.arange(height + 1, dtype=dtype) / height) * math.pi  # phi of row edges
    band = (torch.sin(edges[:-1]) - torch.sin(edges[1:])) * (2 * math.pi / width)  # [H]
    return band[:, None].expand(height, width)
