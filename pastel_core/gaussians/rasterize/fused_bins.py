"""The fused backend's work list: each camera's visible Gaussians front to
back (``depth_order``), then each tile's Gaussians in that order
(``bin_pairs``), in Numba, in parallel, and the same whatever the threads.

Binning is gsplat 1.5.3's bounding box (the pixels within the projected
radius), less the tiles the Gaussian's ellipse at alpha = 1/255 does not
reach: every pixel of such a tile would skip the Gaussian, so dropping the
pair changes no bit of the images or of the gradients (tested), and the
kernels skip the work (18% of the pairs of ``pastel bench raster``'s
scenes, more for elongated or faint Gaussians).
"""

import math
from typing import no_type_check

import numpy as np
from numba import njit, prange

import pastel_core.parallel  # noqa: F401  (the threading layer, before any kernel compiles)
from pastel_core.gaussians.rasterize.fused import LOG_ALPHA_MIN

_RADIX_BITS = 11


def depth_order(depths: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """[C, N]: per camera, the visible Gaussians by increasing depth, ties by index (what a stable argsort
    gives), then -1. A stable LSD radix sort of the depths' bit patterns, mapped so that their unsigned order
    is the floats' order (about 5x faster than a comparison sort at 10k Gaussians)."""
    width = depths.dtype.itemsize * 8
    depths = depths + depths.dtype.type(0)  # -0 to +0, which compare equal
    bits = depths.view(np.uint32 if width == 32 else np.uint64).astype(np.uint64)
    top = np.uint64(1) << np.uint64(width - 1)
    negative = (bits & top) != 0
    keys = np.where(negative, ~bits & ((top - np.uint64(1)) | top), bits | top)
    order = np.empty(depths.shape, np.int64)
    _radix_order(keys, visible, -(-width // _RADIX_BITS), order)
    return order


@njit(nogil=True, cache=True)
@no_type_check
def _radix_order(keys, visible, passes, order):
    num_cams, num = keys.shape
    buckets = 1 << _RADIX_BITS
    mask = np.uint64(buckets - 1)
    key, idx = np.empty(num, np.uint64), np.empty(num, np.int64)
    key2, idx2 = np.empty(num, np.uint64), np.empty(num, np.int64)
    hist = np.empty(buckets + 1, np.int64)
    for c in range(num_cams):
        n = 0
        for g in range(num):
            if visible[c, g]:
                key[n], idx[n] = keys[c, g], g
                n += 1
        for pass_ in range(passes):
            shift = np.uint64(pass_ * _RADIX_BITS)
            hist[:] = 0
            for j in range(n):
                hist[np.int64((key[j] >> shift) & mask) + 1] += 1
            for b in range(buckets):
                hist[b + 1] += hist[b]
            for j in range(n):
                d = np.int64((key[j] >> shift) & mask)
                key2[hist[d]], idx2[hist[d]] = key[j], idx[j]
                hist[d] += 1
            key, key2, idx, idx2 = key2, key, idx2, idx
        order[c, :n] = idx[:n]
        order[c, n:] = -1


@njit(inline="always", nogil=True)
@no_type_check
def _edge_min(a, b, c, inv_c, fixed, lo, hi):
    """min over t in [lo, hi] of a fixed^2 / 2 + b fixed t + c t^2 / 2 (c > 0, inv_c = 1 / c)."""
    t = min(max(-b * fixed * inv_c, lo), hi)
    return 0.5 * a * fixed * fixed + b * fixed * t + 0.5 * c * t * t


@njit(inline="always", nogil=True)
@no_type_check
def _reaches(mx, my, a, b, c, inv_a, inv_c, reach, x0, x1, y0, y1):
    """Whether the Gaussian's exponent ``(a dx^2 + c dy^2) / 2 + b dx dy`` comes within ``reach`` anywhere on the
    rectangle [x0, x1] x [y0, y1] of pixel centres (float64; the minimum of a convex quadratic: 0 inside, else
    on an edge). No pixel of a tile it does not reach has alpha >= 1/255."""
    if not (a > 0.0 and c > 0.0):
        return True  # not positive definite (or NaN): keep the pair, as the bounding box alone would
    if x0 <= mx <= x1 and y0 <= my <= y1:
        return True
    dx0, dx1, dy0, dy1 = x0 - mx, x1 - mx, y0 - my, y1 - my
    low = min(_edge_min(a, b, c, inv_c, dx0, dy0, dy1), _edge_min(a, b, c, inv_c, dx1, dy0, dy1))
    low = min(low, _edge_min(c, b, a, inv_a, dy0, dx0, dx1), _edge_min(c, b, a, inv_a, dy1, dx0, dx1))
    return low <= reach


@njit(inline="always", nogil=True)
@no_type_check
def _tile_box(means2d, radii, cam, g, tile, width, height):
    """The tiles (tx0, tx1, ty0, ty1), inclusive, of the pixels ``ceil(mean - r) .. floor(mean + r)`` (clamped
    to the image); empty (tx1 < tx0) when the box misses the image."""
    x0 = max(math.ceil(means2d[cam, g, 0] - radii[cam, g, 0]), 0.0)
    y0 = max(math.ceil(means2d[cam, g, 1] - radii[cam, g, 1]), 0.0)
    x1 = min(math.floor(means2d[cam, g, 0] + radii[cam, g, 0]), width - 1.0)
    y1 = min(math.floor(means2d[cam, g, 1] + radii[cam, g, 1]), height - 1.0)
    if x1 < x0 or y1 < y0:
        return 0, -1, 0, -1
    return int(x0) // tile, int(x1) // tile, int(y0) // tile, int(y1) // tile


@njit(inline="always", nogil=True)
@no_type_check
def _next_entry(cam, j, num_order):
    """The (camera, position) after (cam, j) in the flattened ``order``."""
    return (cam + 1, 0) if j + 1 == num_order else (cam, j + 1)


@njit(nogil=True, cache=True, error_model="numpy")
@no_type_check
def _box_pairs(order, means2d, radii, tile, width, height, lo, hi):
    """How many tiles the boxes of the entries ``lo:hi`` of the flattened ``order`` cover (a bound). The entries'
    camera and position are stepped, not divided out (two integer divisions an entry: a fifth of this pass)."""
    num_order = order.shape[1]
    total = 0
    cam_next, j_next = lo // num_order, lo % num_order
    for _ in range(lo, hi):
        cam, j = cam_next, j_next
        cam_next, j_next = _next_entry(cam, j, num_order)
        g = order[cam, j]
        if g >= 0:
            tx0, tx1, ty0, ty1 = _tile_box(means2d, radii, cam, g, tile, width, height)
            total += max(tx1 - tx0 + 1, 0) * max(ty1 - ty0 + 1, 0)
    return total


@njit(nogil=True, cache=True, error_model="numpy")
@no_type_check
def _bin_chunk(order, means2d, radii, conics, log_opacity, tile, tiles_x, tiles_y, width, height, lo, hi, counts,
               pair_tile, pair_gaussian):
    """The pairs of the entries ``lo:hi`` of the flattened ``order``, in order, into ``pair_tile`` and
    ``pair_gaussian``; ``counts[t]`` counts tile t's. Returns how many."""
    num_order = order.shape[1]
    per_image = tiles_x * tiles_y
    n = 0
    cam_next, j_next = lo // num_order, lo % num_order
    for _ in range(lo, hi):
        cam, j = cam_next, j_next
        cam_next, j_next = _next_entry(cam, j, num_order)
        g = order[cam, j]
        if g < 0:
            continue
        tx0, tx1, ty0, ty1 = _tile_box(means2d, radii, cam, g, tile, width, height)
        mx, my = np.float64(means2d[cam, g, 0]), np.float64(means2d[cam, g, 1])
        a, b, c = np.float64(conics[cam, g, 0]), np.float64(conics[cam, g, 1]), np.float64(conics[cam, g, 2])
        inv_a, inv_c = 1.0 / a, 1.0 / c
        # alpha >= 1/255 needs exponent <= log(255 o); the margin covers the kernels' float32 rounding
        reach = np.float64(log_opacity[g]) - LOG_ALPHA_MIN
        reach += 1e-3 + 1e-4 * abs(reach)
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                if _reaches(mx, my, a, b, c, inv_a, inv_c, reach, tx * tile, tx * tile + tile - 1.0, ty * tile,
                            ty * tile + tile - 1.0):
                    t = cam * per_image + ty * tiles_x + tx
                    pair_tile[n] = t
                    pair_gaussian[n] = g
                    counts[t] += 1
                    n += 1
    return n


@njit(parallel=True, nogil=True, cache=True)
@no_type_check
def bin_pairs(order, means2d, radii, conics, log_opacity, tile, tiles_x, tiles_y, width, height, chunks):
    """(start [tiles + 1], gaussian [pairs]): each tile's Gaussians front to back, tiles of camera ``c`` from
    ``c tiles_x tiles_y``. ``order[c]``: camera c's visible Gaussians front to back, -1 after the last one.
    A Gaussian covers the tiles of the pixels ``ceil(mean - r) .. floor(mean + r)`` (clamped to the image) that
    its ellipse at alpha = 1/255 reaches (the others would composite nothing). Parallel over chunks of
    ``order`` (one per thread): each lists its pairs, then writes them at its offsets in every tile, so that
    each tile's list is in ``order``'s order whatever the chunks."""
    num_cams, num_order = order.shape
    num_tiles = num_cams * tiles_x * tiles_y
    total = num_cams * num_order
    chunks = max(1, min(chunks, total))
    bound = np.empty(chunks + 1, np.int64)
    bound[0] = 0
    for k in prange(chunks):
        bound[k + 1] = _box_pairs(order, means2d, radii, tile, width, height, k * total // chunks,
                                  (k + 1) * total // chunks)
    for k in range(chunks):
        bound[k + 1] += bound[k]
    pair_tile = np.empty(bound[-1], np.int64)
    pair_gaussian = np.empty(bound[-1], np.int64)
    found = np.empty(chunks, np.int64)
    counts = np.zeros((chunks, num_tiles), np.int64)
    for k in prange(chunks):
        found[k] = _bin_chunk(order, means2d, radii, conics, log_opacity, tile, tiles_x, tiles_y, width, height,
                              k * total // chunks, (k + 1) * total // chunks, counts[k],
                              pair_tile[bound[k]:bound[k + 1]], pair_gaussian[bound[k]:bound[k + 1]])
    start = np.zeros(num_tiles + 1, np.int64)
    fill = np.empty((chunks, num_tiles), np.int64)
    for t in range(num_tiles):
        at = start[t]
        for k in range(chunks):
            fill[k, t] = at
            at += counts[k, t]
        start[t + 1] = at
    gaussian = np.empty(start[-1], np.int64)
    for k in prange(chunks):
        for j in range(bound[k], bound[k] + found[k]):
            t = pair_tile[j]
            gaussian[fill[k, t]] = pair_gaussian[j]
            fill[k, t] += 1
    return start, gaussian
