"""The dense reference renderer: every pixel against every visible Gaussian,
plain autograd. Slow and memory-hungry by design (C x H x W x N); it is what
the fast backends are tested against, and it must stay obviously right.

Compositing as gsplat 1.5.3 does it, per pixel
front to back in camera-z order: ``sigma = (a dx^2 + c dy^2) / 2 + b dx dy``,
``alpha = min(0.999, o exp(-sigma))``, skipped when ``sigma < 0`` or
``alpha < 1/255``; with ``T`` the transmittance before a Gaussian, it stops
*before* the first Gaussian whose ``T (1 - alpha)`` would be ``<= 1e-4``
(that one is not composited). Outputs: colour ``sum w c + T bg``, alpha
``1 - T``, and expected depth ``sum w z / max(alpha, 1e-10)`` (camera z of
the centres). Pixel (i, j) is evaluated at (j, i) (pastel's centres).
"""

from dataclasses import dataclass

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.gaussians.rasterize.project import ALPHA_MIN, Projected

ALPHA_MAX = 0.999
T_STOP = 1e-4


@dataclass(frozen=True)
class Rendered:
    rgb: Float[Tensor, "C H W D"]
    depth: Float[Tensor, "C H W"]  # expected camera z, 0 where alpha is 0
    alpha: Float[Tensor, "C H W"]


def composite_dense(proj: Projected, opacities: Float[Tensor, " N"], colors: Float[Tensor, "*C N D"], width: int,
                    height: int, background: Float[Tensor, "3"] | None = None) -> Rendered:
    num_cams = proj.means2d.shape[0]
    dtype = proj.means2d.dtype
    dev = proj.means2d.device
    v, u = torch.meshgrid(torch.arange(height, dtype=dtype, device=dev), torch.arange(width, dtype=dtype, device=dev),
                          indexing="ij")
    pix = torch.stack([u, v], -1).reshape(-1, 2)  # [P, 2]
    rgbs, depths, alphas = [], [], []
    for cam in range(num_cams):
        keep = proj.visible[cam]
        order = torch.argsort(proj.depths[cam][keep], stable=True)
        idx = torch.nonzero(keep)[:, 0][order]
        mean, conic, z = proj.means2d[cam, idx], proj.conics[cam, idx], proj.depths[cam, idx]
        dx, dy = (pix[:, None, :] - mean[None]).unbind(-1)  # [P, N] each
        sigma = 0.5 * (conic[:, 0] * dx**2 + conic[:, 2] * dy**2) + conic[:, 1] * dx * dy
        alpha = torch.clamp(opacities[idx] * torch.exp(-sigma), max=ALPHA_MAX)
        alpha = torch.where((sigma >= 0) & (alpha >= ALPHA_MIN), alpha, torch.zeros_like(alpha))
        t_after = torch.cumprod(1.0 - alpha, dim=1)
        t_before = torch.cat([torch.ones_like(t_after[:, :1]), t_after[:, :-1]], 1)
        included = torch.cumsum((t_after <= T_STOP).to(torch.int64), dim=1) == 0  # before the first stop
        weight = alpha * t_before * included
        t_final = 1.0 - weight.sum(1)  # = the product of (1 - alpha) over the included Gaussians
        colour = weight @ (colors[cam] if colors.dim() == 3 else colors)[idx]
        if background is not None:
            colour = colour + t_final[:, None] * background
        alpha_out = 1.0 - t_final
        depth = (weight @ z) / alpha_out.clamp_min(1e-10)
        rgbs.append(colour.reshape(height, width, -1))
        depths.append(depth.reshape(height, width))
        alphas.append(alpha_out.reshape(height, width))
    return Rendered(torch.stack(rgbs), torch.stack(depths), torch.stack(alphas))
