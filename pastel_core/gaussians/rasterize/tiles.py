"""Tiled compositing in plain PyTorch (CPU or CUDA), the same result as
``reference.composite_dense`` at a fraction of the work.

1. Binning: each visible Gaussian's per-axis box (``Projected.radii``; outside
   it alpha < 1/255, since the quadratic form is at least ``dx^2 / (2 Sxx)``)
   covers a range of ``tile x tile`` pixel tiles. (tile, depth rank) pairs
   are sorted once, giving each tile its Gaussians front to back.
2. Buckets: tiles with lists of similar length (next power of two) are
   processed together as ``[B, P, L]`` blocks, padded with empty Gaussians.
3. Chunks: each bucket walks its lists in chunks of ``chunk`` Gaussians,
   carrying each pixel's transmittance and whether it has stopped (gsplat's
   exclusive stop before ``T (1 - alpha) <= 1e-4``), and ends early once
   every pixel of the bucket has stopped.

Gradients come from autograd here; an analytic backward that keeps memory
small is the next step (issue 5).
"""

import torch
from torch import Tensor

from pastel_core.gaussians.rasterize.project import ALPHA_MIN, Projected
from pastel_core.gaussians.rasterize.reference import ALPHA_MAX, T_STOP, Rendered


def _tile_lists(proj: Projected, cam: int, width: int, height: int, tile: int):
    """Sorted Gaussian ids per tile: (ids [K], tile of each pair [K]) for camera ``cam``."""
    visible = torch.nonzero(proj.visible[cam])[:, 0]
    order = torch.argsort(proj.depths[cam, visible].detach(), stable=True)
    ids = visible[order]  # front to back
    mean = proj.means2d[cam, ids].detach()
    radius = proj.radii[cam, ids].to(mean.dtype)
    tiles_x, tiles_y = (width + tile - 1) // tile, (height + tile - 1) // tile
    lo = torch.ceil(mean - radius).clamp_min(0)
    hi = torch.floor(mean + radius)
    hi = torch.stack([hi[:, 0].clamp(max=width - 1), hi[:, 1].clamp(max=height - 1)], -1)
    t0 = torch.div(lo, tile, rounding_mode="floor").long()
    t1 = torch.div(hi, tile, rounding_mode="floor").long()
    nx, ny = (t1[:, 0] - t0[:, 0] + 1).clamp_min(0), (t1[:, 1] - t0[:, 1] + 1).clamp_min(0)
    count = nx * ny
    rank = torch.repeat_interleave(torch.arange(len(ids)), count)
    offset = torch.arange(int(count.sum())) - torch.repeat_interleave(torch.cumsum(count, 0) - count, count)
    tx = t0[rank, 0] + offset % nx[rank]
    ty = t0[rank, 1] + torch.div(offset, nx[rank], rounding_mode="floor")
    tile_id = ty * tiles_x + tx
    key = tile_id * max(1, len(ids)) + rank  # by tile, then front to back
    sort = torch.argsort(key)
    return ids[rank[sort]], tile_id[sort], tiles_x, tiles_y


def _untile(x: Tensor, tiles_y: int, tiles_x: int, tile: int, height: int, width: int) -> Tensor:
    """[tiles, P, ...] in row-major tile order -> [H, W, ...]."""
    x = x.reshape(tiles_y, tiles_x, tile, tile, *x.shape[2:]).transpose(1, 2)
    return x.reshape(tiles_y * tile, tiles_x * tile, *x.shape[4:])[:height, :width]


def composite_tiles(proj: Projected, opacities: Tensor, colors: Tensor, width: int, height: int,
                    background: Tensor | None = None, tile: int = 8, chunk: int = 64) -> Rendered:
    dtype = proj.means2d.dtype
    num_cams = proj.means2d.shape[0]
    dy, dx = torch.meshgrid(torch.arange(tile), torch.arange(tile), indexing="ij")
    local = torch.stack([dx.reshape(-1), dy.reshape(-1)], -1)  # [P, 2] pixel offsets in a tile
    rgbs, depths, alphas = [], [], []
    for cam in range(num_cams):
        ids, tile_of, tiles_x, tiles_y = _tile_lists(proj, cam, width, height, tile)
        num_tiles = tiles_x * tiles_y
        length = torch.bincount(tile_of, minlength=num_tiles)
        start = torch.cumsum(length, 0) - length
        img_c = torch.zeros(num_tiles, tile * tile, 3, dtype=dtype)
        img_d = torch.zeros(num_tiles, tile * tile, dtype=dtype)
        img_t = torch.ones(num_tiles, tile * tile, dtype=dtype)
        busy = torch.nonzero(length)[:, 0]
        bucket = torch.ceil(torch.log2(length[busy].to(torch.float64))).long()
        for b in torch.unique(bucket).tolist():
            tiles = busy[bucket == b]
            size = int(length[tiles].max())
            slot = torch.arange(size)
            pad = slot[None] >= length[tiles, None]  # [B, L]
            gid = torch.where(pad, 0, ids[(start[tiles, None] + slot[None]).clamp(max=max(0, len(ids) - 1))])
            origin = torch.stack([tiles % tiles_x, torch.div(tiles, tiles_x, rounding_mode="floor")], -1) * tile
            pix = (origin[:, None, :] + local[None]).to(dtype)  # [B, P, 2]
            trans = torch.ones(len(tiles), tile * tile, dtype=dtype)
            alive = torch.ones(len(tiles), tile * tile, dtype=torch.bool)
            acc_c = torch.zeros(len(tiles), tile * tile, 3, dtype=dtype)
            acc_d = torch.zeros(len(tiles), tile * tile, dtype=dtype)
            for l0 in range(0, size, chunk):
                g, g_pad = gid[:, l0:l0 + chunk], pad[:, l0:l0 + chunk]
                mean, conic = proj.means2d[cam, g], proj.conics[cam, g]  # [B, Lc, 2], [B, Lc, 3]
                ddx = pix[:, :, None, 0] - mean[:, None, :, 0]  # [B, P, Lc]
                ddy = pix[:, :, None, 1] - mean[:, None, :, 1]
                sigma = (0.5 * (conic[:, None, :, 0] * ddx**2 + conic[:, None, :, 2] * ddy**2)
                         + conic[:, None, :, 1] * ddx * ddy)
                alpha = torch.clamp(opacities[g][:, None, :] * torch.exp(-sigma), max=ALPHA_MAX)
                keep = (sigma >= 0) & (alpha >= ALPHA_MIN) & ~g_pad[:, None, :]
                alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
                t_after = trans[..., None] * torch.cumprod(1.0 - alpha, dim=-1)
                t_before = torch.cat([trans[..., None], t_after[..., :-1]], -1)
                stops = t_after <= T_STOP
                included = alive[..., None] & (torch.cumsum(stops.to(torch.int64), -1) == 0)
                weight = alpha * t_before * included
                acc_c = acc_c + weight @ colors[g]  # [B, P, Lc] @ [B, Lc, 3]
                acc_d = acc_d + (weight * proj.depths[cam, g][:, None, :]).sum(-1)
                trans = trans - weight.sum(-1)
                alive = alive & ~(stops & alive[..., None]).any(-1)
                if not bool(alive.any()):
                    break
            img_c = img_c.index_put((tiles,), acc_c)
            img_d = img_d.index_put((tiles,), acc_d)
            img_t = img_t.index_put((tiles,), trans)
        grid = (tiles_y, tiles_x, tile, height, width)
        colour, transmittance, depth_sum = _untile(img_c, *grid), _untile(img_t, *grid), _untile(img_d, *grid)
        if background is not None:
            colour = colour + transmittance[..., None] * background
        alpha_out = 1.0 - transmittance
        rgbs.append(colour)
        depths.append(depth_sum / alpha_out.clamp_min(1e-10))
        alphas.append(alpha_out)
    return Rendered(torch.stack(rgbs), torch.stack(depths), torch.stack(alphas))
