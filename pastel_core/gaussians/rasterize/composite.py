"""The tiled compositor of the ``torch`` backend, with an analytic backward.

Per (tile, Gaussian) pair the log-alpha ``E = log o - sigma`` is a quadratic
in the tile's pixel coordinates (u, v), centred on the tile:
``E = [1, u, v, u^2, u v, v^2] . Q``. The six coefficients Q of every pair are
built with differentiable torch ops (so autograd carries their gradients on to
means, conics and opacities), and one small matrix product per chunk turns
them into ``E`` for every pixel of a block of tiles; its gradient is another
small product (the moments of dL/dE over the tile's pixels).

Forward, per block of tiles and front to back in chunks of ``chunk`` Gaussians
(gsplat 1.5.3's rules):
``alpha = min(0.999, exp(E))``, zero below 1/255; the transmittance is
carried from chunk to chunk; a pixel stops *before* the first Gaussian that
would take its transmittance to <= 1e-4 (that one is not composited), and a
block ends early once all its pixels have stopped. The exponent is clamped at
-20 before ``exp`` (alpha there is far below 1/255 anyway): torch's ``exp``
is about 15x slower on large negative inputs.

Saved for the backward: each chunk's alpha and the transmittance at its start,
that is 4 bytes per evaluated pair in float32. The backward walks the chunks
back to front, recomputes the transmittance within each chunk by a cumulative
product (stable, unlike dividing by ``1 - alpha``), and uses
``dL/dalpha_k = T_k (g . f_k) - S_k / (1 - alpha_k)`` with ``S_k`` the
suffix sum of ``w_j (g . f_j)`` over later composited Gaussians plus
``T_final dL/dT_final``; ``dE = alpha dL/dalpha``, zero where alpha was
clamped at 0.999 or skipped (gsplat zeroes the same gradients).

gsplat also skips pairs with ``sigma < 0``; the conic here is positive
definite by construction (the 0.3 dilation), so sigma >= 0 up to rounding
and there is no such test.
"""

import math

import torch
from torch import Tensor

from pastel_core.gaussians.rasterize.fused_autograd import composite_fused
from pastel_core.gaussians.rasterize.project import ALPHA_MIN, Projected
from pastel_core.gaussians.rasterize.reference import ALPHA_MAX, T_STOP, Rendered
from pastel_core.gaussians.rasterize.tiles import Block, bin_tiles, plan_blocks, tile_pixels, untile

EXP_FLOOR = -20.0
LN2 = math.log(2.0)
PAD_LOG_ALPHA = -100.0
# alpha >= this was clamped at 0.999 (exp(log 0.999) may land an ulp or two away from 0.999 in float32).
ALPHA_CLAMPED = ALPHA_MAX - 1e-6


def pixel_monomials(tile: int, like: Tensor) -> Tensor:
    """[P, 6]: (1, u, v, u^2, u v, v^2) of each pixel, with (u, v) relative to the tile's centre."""
    uv = tile_pixels(tile, like.device).to(like.dtype) - (tile - 1) / 2
    u, v = uv.unbind(-1)
    return torch.stack([torch.ones_like(u), u, v, u * u, u * v, v * v], -1)


def log_alpha_coefficients(means2d: Tensor, conics: Tensor, opacities: Tensor, centres: Tensor) -> Tensor:
    """[K, 6] coefficients Q of ``E = log o - sigma`` in (u, v) = pixel - tile centre."""
    mx, my = (means2d - centres).unbind(-1)  # the mean relative to the tile centre
    a, b, c = conics.unbind(-1)
    constant = torch.log(opacities) - (0.5 * a * mx * mx + 0.5 * c * my * my + b * mx * my)
    return torch.stack([constant, a * mx + b * my, c * my + b * mx, -0.5 * a, -b, -0.5 * c], -1)


def _below_alpha_min(dtype: torch.dtype) -> float:
    """The largest value below 1/255 in ``dtype``: ``threshold`` keeps what is above it, i.e. alpha >= 1/255."""
    return float(torch.nextafter(torch.tensor(ALPHA_MIN, dtype=dtype), torch.tensor(0.0, dtype=dtype)))


def _alpha(q2: Tensor, monomials_t: Tensor, below: float) -> Tensor:
    """[B, L, P] alpha = min(0.999, 2^E2) from [B, L, 6] log2-alpha coefficients, zero below 1/255.

    ``exp2`` with coefficients pre-scaled by 1 / ln 2 is about 3x faster than torch's ``exp`` here.
    """
    alpha = torch.matmul(q2, monomials_t).clamp_(EXP_FLOOR / LN2, math.log2(ALPHA_MAX)).exp2_()
    return torch.nn.functional.threshold_(alpha, below, 0.0)  # keeps alpha >= 1/255


def _weights(alpha: Tensor, t_start: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Per [B, L, P] pair: the composited weight ``w = alpha T`` (0 from a pixel's stop on), the
    transmittance after the Gaussian, and ``alpha / (1 - alpha)``.

    ``T = T_after / (1 - alpha)`` (``1 - alpha >= 0.001``) keeps every tensor contiguous (a cumulative
    product into a strided view of a larger buffer is several times slower), and the stop is a
    ``threshold`` of ``T_after``: boolean masks cost several passes each on CPU.
    """
    one_minus = 1.0 - alpha
    t_after = torch.cumprod(one_minus, 1).mul_(t_start[:, None])
    ratio = torch.div(alpha, one_minus, out=one_minus)
    return torch.nn.functional.threshold(t_after, T_STOP, 0.0).mul_(ratio), t_after, ratio


class _Composite(torch.autograd.Function):
    """Sums ``w f`` per pixel over each tile's list; ``f`` gets a last channel of ones, so that the
    last output channel is ``sum w = 1 - T_final``, the alpha.

    Layout ``[B, L, P]`` (tiles, Gaussians of the chunk, pixels): the scans run over a middle
    dimension (vectorised over pixels), and every small matrix product has the tile's 64 pixels or
    the chunk's Gaussians as its output columns (products with 5 or 6 output columns are 5x slower).
    """

    @staticmethod
    def forward(ctx, q_pairs: Tensor, feat_pairs: Tensor, blocks: list[Block], num_tiles: int, tile: int,
                chunk: int):
        dtype = q_pairs.dtype
        q_all = torch.cat([q_pairs, q_pairs.new_tensor([[PAD_LOG_ALPHA, 0, 0, 0, 0, 0]])]) / LN2
        f_all = _with_ones(feat_pairs)
        below = _below_alpha_min(dtype)
        monomials_t = pixel_monomials(tile, q_pairs).T.contiguous()  # [6, P]
        out = q_pairs.new_zeros(num_tiles, tile * tile, f_all.shape[1])
        saved = []
        for block in blocks:
            q = q_all[block.pairs]  # [B, L, 6]
            f_t = f_all[block.pairs].transpose(1, 2).contiguous()  # [B, F + 1, L]
            t_run = block.valid_pixels.to(dtype)  # 0 once a pixel has stopped (or lies outside the image)
            acc = q.new_zeros(len(block.tiles), f_t.shape[1], tile * tile)  # [B, F + 1, P]
            chunks = []
            for index, rows in enumerate(block.rows):
                l0 = index * chunk
                t_start = t_run[:rows]
                alpha = _alpha(q[:rows, l0:l0 + chunk], monomials_t, below)
                weight, t_after, _ = _weights(alpha, t_start)
                t_last = t_after[:, -1]
                acc[:rows].baddbmm_(f_t[:rows, :, l0:l0 + chunk], weight)
                chunks.append((alpha, t_start))
                t_run = t_run.clone()
                t_run[:rows] = t_last.masked_fill(t_last <= T_STOP, 0.0)
                if not bool(t_run[:rows].any()):  # later chunks only cover (a prefix of) these rows
                    break
            out[block.tiles] = acc.transpose(1, 2)
            saved.append(chunks)
        ctx.blocks, ctx.saved, ctx.chunk, ctx.tile = blocks, saved, chunk, tile
        ctx.save_for_backward(f_all)
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out: Tensor):
        (f_all,) = ctx.saved_tensors  # [K + 1, F + 1]: features, ones, and the padding row
        num_pairs = len(f_all) - 1
        monomials_t = pixel_monomials(ctx.tile, f_all).T.contiguous()  # [6, P]
        grad_q = f_all.new_zeros(num_pairs + 1, 6)
        grad_f = f_all.new_zeros(num_pairs + 1, f_all.shape[1])
        for block, chunks in zip(ctx.blocks, ctx.saved, strict=True):
            g_t = grad_out[block.tiles].transpose(1, 2).contiguous()  # [B, F + 1, P]
            f = f_all[block.pairs]  # [B, L, F + 1]
            gq_t = f.new_zeros(len(block.tiles), 6, block.pairs.shape[1])
            gf_t = f.new_zeros(len(block.tiles), f.shape[-1], block.pairs.shape[1])
            later_total = f.new_zeros(len(block.tiles), g_t.shape[-1])  # sum w (g . f) of later chunks
            for index in reversed(range(len(chunks))):
                alpha, t_start = chunks[index]
                rows, l0 = alpha.shape[0], index * ctx.chunk
                l1 = l0 + alpha.shape[1]
                weight, _, ratio = _weights(alpha, t_start)
                g_dot_f = torch.bmm(f[:rows, l0:l1], g_t[:rows])  # [B, Lc, P]
                weighted = weight * g_dot_f
                cum = torch.cumsum(weighted, 1)
                total = cum[:, -1]
                # S_k = sum_{j > k} w_j (g . f_j);
                # dL/dE_k = alpha_k dL/dalpha_k = w_k (g . f_k) - S_k alpha_k / (1 - alpha_k).
                # From a pixel's stop on, w = 0 and so S = 0: those pairs get no gradient without a mask.
                later = (later_total[:rows] + total)[:, None] - cum
                grad_e = torch.addcmul(weighted, later, ratio, value=-1.0)
                if bool(block.opaque[:rows, l0:l1].any()):  # alpha clamped at 0.999: no gradient through it
                    grad_e.masked_fill_(alpha >= ALPHA_CLAMPED, 0.0)
                gq_t[:rows, :, l0:l1] = torch.bmm(monomials_t.expand(rows, -1, -1), grad_e.transpose(1, 2))
                gf_t[:rows, :, l0:l1] = torch.bmm(g_t[:rows], weight.transpose(1, 2))
                later_total = later_total.clone()
                later_total[:rows] += total
            grad_q.index_add_(0, block.pairs.reshape(-1), gq_t.transpose(1, 2).reshape(-1, 6))
            grad_f.index_add_(0, block.pairs.reshape(-1), gf_t.transpose(1, 2).reshape(-1, f.shape[-1]))
        return grad_q[:num_pairs], grad_f[:num_pairs, :-1], None, None, None, None


def _with_ones(feat_pairs: Tensor) -> Tensor:
    """[K + 1, F + 1]: the features with a channel of ones, and the empty padding Gaussian."""
    return torch.cat([torch.cat([feat_pairs, feat_pairs.new_ones(len(feat_pairs), 1)], 1),
                      feat_pairs.new_zeros(1, feat_pairs.shape[1] + 1)])


def composite_tiles(proj: Projected, opacities: Tensor, colors: Tensor, width: int, height: int,
                    background: Tensor | None = None, tile: int = 8, chunk: int = 64,
                    budget: int = 1 << 19, fused_kernels: bool = False) -> Rendered:
    """Colour, expected depth and alpha per camera; ``colors`` is [N, D] or per camera [C, N, D].

    ``fused_kernels``: bin and composite with the Numba kernels of ``fused.py`` (CPU tensors only), else with
    torch ops in blocks of ``budget`` elements and chunks of ``chunk`` Gaussians."""
    if fused_kernels:
        colour, depth, alpha = composite_fused(proj, opacities, colors, width, height, tile)
        if background is not None:
            colour = colour + (1.0 - alpha)[..., None] * background
        return Rendered(colour, depth, alpha)
    bins = bin_tiles(proj, width, height, tile)
    g, cam = bins.gaussian, bins.camera
    centres = bins.origin.to(proj.means2d.dtype) + (tile - 1) / 2
    q = log_alpha_coefficients(proj.means2d[cam, g], proj.conics[cam, g], opacities[g], centres)
    rgb = colors[cam, g] if colors.dim() == 3 else colors[g]
    feat = torch.cat([rgb, proj.depths[cam, g, None]], -1)
    blocks = plan_blocks(bins, width, height, opacities.detach()[g] >= ALPHA_CLAMPED, budget, chunk)
    image = untile(_Composite.apply(q, feat, blocks, bins.num_tiles, tile, chunk), bins, height, width)
    return _rendered(image, rgb.shape[-1], background)


def _rendered(image: Tensor, d: int, background: Tensor | None) -> Rendered:
    """Colour, depth and alpha from the composited [C, H, W, D + 2] sums (colour, w z, alpha)."""
    colour, alpha = image[..., :d], image[..., d + 1]
    if background is not None:
        colour = colour + (1.0 - alpha)[..., None] * background
    return Rendered(colour, image[..., d] / alpha.clamp_min(1e-10), alpha)
