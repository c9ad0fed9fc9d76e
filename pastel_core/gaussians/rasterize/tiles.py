"""Binning Gaussians into pixel tiles, and the work plan of the tiled compositor.

1. Binning: each visible Gaussian's per-axis box (``Projected.radii``; outside
   it alpha < 1/255, since the quadratic form is at least ``dx^2 / (2 Sxx)``)
   covers a range of ``tile x tile`` pixel tiles. (tile, depth rank) pairs
   are sorted once per camera, giving each tile its Gaussians front to back
   (camera z of the centres, global per Gaussian, as gsplat sorts). Tiles of
   all cameras share one index: ``cam * tiles_per_image + tile``.
2. Plan: tiles sorted by list length are processed together as ``[B, P, L]``
   blocks of at most ``budget`` pixel-Gaussian elements per chunk (so that a
   chunk stays in cache); each chunk runs only over the tiles whose lists
   reach it, and lists are padded with an empty Gaussian (``num_pairs``).
"""

from dataclasses import dataclass

import torch
from jaxtyping import Int
from torch import Tensor

from pastel_core.gaussians.rasterize.project import Projected


@dataclass(frozen=True)
class TileBins:
    gaussian: Int[Tensor, " K"]  # Gaussian id of each (tile, Gaussian) pair, front to back within a tile
    camera: Int[Tensor, " K"]
    tile: Int[Tensor, " K"]  # global tile index of each pair, non-decreasing
    origin: Int[Tensor, "K 2"]  # pixel (x, y) of the tile's top-left pixel
    tile_size: int
    tiles_x: int
    tiles_y: int
    num_cams: int

    @property
    def num_tiles(self) -> int:
        return self.num_cams * self.tiles_x * self.tiles_y


@dataclass(frozen=True)
class Block:
    """Tiles composited together, longest list first: ``pairs[b, l]`` indexes TileBins pairs
    (``num_pairs`` = padding); chunk ``i`` covers the first ``rows[i]`` tiles, those whose lists reach it."""

    tiles: Int[Tensor, " B"]
    pairs: Int[Tensor, "B L"]
    rows: list[int]
    valid_pixels: Tensor  # [B, P] bool: inside the image (tiles may overhang the border)
    opaque: Tensor  # [B, L] bool: opacity near 0.999, where alpha may be clamped


def bin_tiles(proj: Projected, width: int, height: int, tile: int = 8) -> TileBins:
    tiles_x, tiles_y = (width + tile - 1) // tile, (height + tile - 1) // tile
    per_image = tiles_x * tiles_y
    parts, dev = [], proj.means2d.device
    for cam in range(proj.means2d.shape[0]):
        visible = torch.nonzero(proj.visible[cam])[:, 0]
        order = torch.argsort(proj.depths[cam, visible].detach(), stable=True)
        ids = visible[order]  # front to back
        mean = proj.means2d[cam, ids].detach()
        radius = proj.radii[cam, ids].to(mean.dtype)
        # Pixel (i, j) sits at (j, i): the box covers pixels ceil(mean - r) .. floor(mean + r).
        lo = torch.ceil(mean - radius).clamp_min(0)
        hi = torch.floor(mean + radius)
        hi = torch.stack([hi[:, 0].clamp(max=width - 1), hi[:, 1].clamp(max=height - 1)], -1)
        t0 = torch.div(lo, tile, rounding_mode="floor").long()
        t1 = torch.div(hi, tile, rounding_mode="floor").long()
        nx, ny = (t1[:, 0] - t0[:, 0] + 1).clamp_min(0), (t1[:, 1] - t0[:, 1] + 1).clamp_min(0)
        count = nx * ny
        rank = torch.repeat_interleave(torch.arange(len(ids), device=dev), count)
        first = torch.repeat_interleave(torch.cumsum(count, 0) - count, count)
        offset = torch.arange(int(count.sum()), device=dev) - first
        tx = t0[rank, 0] + offset % nx[rank]
        ty = t0[rank, 1] + torch.div(offset, nx[rank], rounding_mode="floor")
        tile_id = ty * tiles_x + tx
        sort = torch.argsort(tile_id * max(1, len(ids)) + rank)  # by tile, then front to back
        rank, tile_id = rank[sort], tile_id[sort]
        origin = torch.stack([tile_id % tiles_x, torch.div(tile_id, tiles_x, rounding_mode="floor")], -1) * tile
        parts.append((ids[rank], torch.full_like(rank, cam), tile_id + cam * per_image, origin))
    gaussian, camera, tile_of, origin = (torch.cat(p) for p in zip(*parts, strict=True))
    return TileBins(gaussian, camera, tile_of, origin, tile, tiles_x, tiles_y, proj.means2d.shape[0])


def tile_pixels(tile: int, device: torch.device | str = "cpu") -> Int[Tensor, "P 2"]:
    """(x, y) offsets of a tile's pixels, row-major."""
    dy, dx = torch.meshgrid(torch.arange(tile, device=device), torch.arange(tile, device=device), indexing="ij")
    return torch.stack([dx.reshape(-1), dy.reshape(-1)], -1)


def plan_blocks(bins: TileBins, width: int, height: int, opaque: Tensor, budget: int = 1 << 19,
                chunk: int = 64) -> list[Block]:
    """Busy tiles sorted by list length, longest first, in blocks of ``budget // (P chunk)`` tiles.

    Within a block, chunk ``i`` runs only over the tiles whose lists are longer than ``i chunk``
    (a prefix, thanks to the order), so padding is at most one partial chunk per tile. ``opaque``
    flags the pairs whose alpha may reach the 0.999 clamp.
    """
    opaque = torch.cat([opaque, opaque.new_zeros(1)])
    num_pairs = len(bins.gaussian)
    length = torch.bincount(bins.tile, minlength=bins.num_tiles)
    start = torch.cumsum(length, 0) - length
    busy = torch.nonzero(length)[:, 0]
    busy = busy[torch.argsort(length[busy], descending=True, stable=True)]
    if len(busy) == 0:
        return []
    per_image = bins.tiles_x * bins.tiles_y
    local = tile_pixels(bins.tile_size, bins.tile.device)
    blocks = []
    for tiles in torch.split(busy, max(1, budget // (bins.tile_size**2 * chunk))):
        lengths = length[tiles]
        size = int(lengths[0])
        slot = torch.arange(size, device=tiles.device)
        pairs = torch.where(slot[None] < lengths[:, None], start[tiles, None] + slot[None], num_pairs)
        rows = [int((lengths > l0).sum()) for l0 in range(0, size, chunk)]
        t = tiles % per_image
        origin = torch.stack([t % bins.tiles_x, torch.div(t, bins.tiles_x, rounding_mode="floor")], -1)
        pix = origin[:, None, :] * bins.tile_size + local[None]  # [B, P, 2]
        valid = (pix[..., 0] < width) & (pix[..., 1] < height)
        blocks.append(Block(tiles, pairs, rows, valid, opaque[pairs]))
    return blocks


def untile(x: Tensor, bins: TileBins, height: int, width: int) -> Tensor:
    """[num_tiles, P, ...] in (camera, tile row, tile column) order -> [C, H, W, ...]."""
    tile, tx, ty = bins.tile_size, bins.tiles_x, bins.tiles_y
    x = x.reshape(bins.num_cams, ty, tx, tile, tile, *x.shape[2:]).transpose(2, 3)
    return x.reshape(bins.num_cams, ty * tile, tx * tile, *x.shape[5:])[:, :height, :width]
