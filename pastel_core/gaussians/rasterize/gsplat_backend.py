"""The ``gsplat`` backend: gsplat 1.5.3's CUDA rasterizer behind pastel's API.

gsplat evaluates pixel (i, j) at (j + 0.5, i + 0.5) of its ``K``; pastel's
pixel centres are at integer coordinates (``geometry.conventions``), so the
principal point is shifted by +0.5 before the call and both backends sample
the same points. Everything else is passed as gsplat expects it: quaternions
(w, x, y, z), post-activation scales and opacities, ``viewmats`` =
``cam_from_world``, ``render_mode="RGB+ED"`` (colour plus expected camera-z
depth, divided by alpha clamped at 1e-10, as the torch backend does), the
classic (not antialiased) mode, eps2d 0.3, unpacked intermediates.

Not runnable without CUDA (gsplat has no CPU path); its test compares it with
the torch backend on the GPU and is skipped elsewhere.
"""

import torch
from torch import Tensor

from pastel_core.errors import BackendError


def gsplat_available() -> bool:
    if not torch.cuda.is_available():
        return False
    try:
        import gsplat  # noqa: F401
    except ImportError:
        return False
    return True


def rasterize_gsplat(means: Tensor, quats_wxyz: Tensor, scales: Tensor, opacities: Tensor, colors: Tensor,
                     cam_from_world: Tensor, K: Tensor, width: int, height: int, near: float, far: float,
                     background: Tensor | None, sh_degree: int | None):
    """(colour [C, H, W, D], depth [C, H, W], alpha [C, H, W], meta) from ``gsplat.rasterization``."""
    if not means.is_cuda:
        raise BackendError("the gsplat backend needs CUDA tensors (gsplat has no CPU path); use backend 'torch'")
    try:
        from gsplat import rasterization
    except ImportError as err:
        raise BackendError("the gsplat backend needs gsplat==1.5.3 (pip install -e '.[gpu]')") from err
    K_gsplat = K.clone()
    K_gsplat[:, 0, 2] += 0.5
    K_gsplat[:, 1, 2] += 0.5
    num_cams = cam_from_world.shape[0]
    d = colors.shape[-1] if sh_degree is None else 3
    backgrounds = None if background is None else background.expand(num_cams, d).contiguous()
    render, alphas, meta = rasterization(
        means, quats_wxyz, scales, opacities, colors, cam_from_world, K_gsplat, width, height,
        near_plane=near, far_plane=far, eps2d=0.3, sh_degree=sh_degree, packed=False, backgrounds=backgrounds,
        render_mode="RGB+ED", rasterize_mode="classic")
    return render[..., :d], render[..., d], alphas[..., 0], meta
