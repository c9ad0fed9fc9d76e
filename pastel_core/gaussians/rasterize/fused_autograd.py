"""The fused compositor (``fused.py``) as a torch autograd function: its inputs
are the projected Gaussians (per camera: screen means, conics, camera z; per
Gaussian: opacity, colour), its outputs the colour, depth and alpha images, and
its backward hands their gradients to autograd, which carries them on
through the projection to every Gaussian parameter and the camera."""

import numba
import numpy as np
import torch
from torch import Tensor

from pastel_core.gaussians.rasterize import fused, fused_bins
from pastel_core.gaussians.rasterize.project import Projected


def _numpy(x: Tensor) -> np.ndarray:
    return x.detach().contiguous().numpy()


class _Fused(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d: Tensor, conics: Tensor, opacities: Tensor, colors: Tensor, depths: Tensor,
                visible: Tensor, radii: Tensor, width: int, height: int, tile: int) -> tuple[Tensor, Tensor, Tensor]:
        num_cams, num = depths.shape
        per_cam = colors.dim() == 3
        rgb = colors if per_cam else colors[None].expand(num_cams, -1, -1)
        feat = torch.cat([rgb, depths[..., None], depths.new_ones(num_cams, num, 1)], -1)  # [C, N, D + 2]
        order = fused_bins.depth_order(_numpy(depths), visible.numpy())
        tiles_x, tiles_y = (width + tile - 1) // tile, (height + tile - 1) // tile
        arrays = {"means2d": _numpy(means2d), "conics": _numpy(conics), "log_opacity": np.log(_numpy(opacities)),
                  "feat": _numpy(feat)}
        dtype = arrays["means2d"].dtype
        start, gaussian = fused_bins.bin_pairs(order, arrays["means2d"], _numpy(radii.to(means2d.dtype)),
                                               arrays["conics"], arrays["log_opacity"], tile, tiles_x, tiles_y,
                                               width, height, numba.get_num_threads())
        consts = fused.constants(dtype)
        num_tiles, num_pix = num_cams * tiles_x * tiles_y, tile * tile
        images = (np.empty((num_cams, height, width, rgb.shape[-1]), dtype), np.empty((num_cams, height, width), dtype),
                  np.empty((num_cams, height, width), dtype))  # colour, depth, alpha
        t_final = np.empty((num_tiles, num_pix), dtype)
        last = np.empty((num_tiles, num_pix), np.int32)
        fused.composite_forward(arrays["means2d"], arrays["conics"], arrays["log_opacity"], arrays["feat"], start,
                                gaussian, tile, tiles_x, tiles_x * tiles_y, width, height, consts, *images, t_final,
                                last)
        ctx.arrays = (arrays, start, gaussian, consts, t_final, last, tile, tiles_x, tiles_x * tiles_y, per_cam,
                      images[1], images[2])
        ctx.save_for_backward(opacities)
        return tuple(torch.from_numpy(image) for image in images)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_rgb: Tensor | None, grad_depth: Tensor | None, grad_alpha: Tensor | None):
        arrays, start, gaussian, consts, t_final, last, tile, tiles_x, per_image, per_cam, depth, alpha = ctx.arrays
        (opacities,) = ctx.saved_tensors
        dtype = arrays["means2d"].dtype
        num_cams, num, num_feat = arrays["feat"].shape
        height, width = depth.shape[1:]
        given = lambda g, shape: np.zeros(shape, dtype) if g is None else _numpy(g.to(opacities.dtype))  # noqa: E731
        image_grads = (given(grad_rgb, (num_cams, height, width, num_feat - 2)), given(grad_depth, depth.shape),
                       given(grad_alpha, alpha.shape))
        pair_grad = np.empty((len(gaussian), 5 + num_feat), dtype)
        fused.composite_backward(arrays["means2d"], arrays["conics"], arrays["log_opacity"], arrays["feat"], start,
                                 gaussian, tile, tiles_x, per_image, consts, t_final, last, *image_grads, depth, alpha,
                                 pair_grad, fused.feature_tuple(num_feat))
        grads = np.zeros((num_cams, num, pair_grad.shape[1]), dtype)  # means2d, conics, log opacity, features
        fused.scatter_pair_grads(pair_grad, start, gaussian, per_image, grads)
        grads = torch.from_numpy(grads)
        grad_means2d, grad_conics, grad_feat = grads[..., :2], grads[..., 2:5], grads[..., 6:]
        grad_log_opacity = grads[..., 5].sum(0)
        grad_colors = grad_feat[..., :-1] if per_cam else grad_feat[..., :-1].sum(0)
        # dL/do = dL/dlog(o) / o, only where some pair was composited (a Gaussian of opacity 0 has none, and
        # its 0 / 0 would be NaN)
        grad_opacity = torch.where(grad_log_opacity != 0, grad_log_opacity / opacities.detach(), 0.0)
        return (grad_means2d, grad_conics, grad_opacity, grad_colors, grad_feat[..., -1], None, None, None, None,
                None)


def composite_fused(proj: Projected, opacities: Tensor, colors: Tensor, width: int, height: int,
                    tile: int = 8) -> tuple[Tensor, Tensor, Tensor]:
    """Colour [C, H, W, D], expected depth and alpha [C, H, W] (sum w colour, sum w z / max(alpha, 1e-10), sum w),
    front to back over the tiles' lists, by the fused kernels (CPU tensors)."""
    if proj.means2d.device.type != "cpu":
        raise ValueError(f"the fused compositor runs on CPU tensors, got {proj.means2d.device}")
    return _Fused.apply(proj.means2d, proj.conics, opacities, colors, proj.depths, proj.visible, proj.radii, width,
                        height, tile)
