"""Fused CPU kernels of the panorama build (Numba), one pass over the points each.

Why not torch: op-by-op torch makes about 40 full passes over the 35 M points
of a 200-frame video (projection, two ``hypot``, two ``atan2``, indices, keys,
three ``scatter_reduce``, per-frame counts) and measured 8-10x the cost of one
``atan2`` plus one ``scatter_reduce`` (``pastel bench panorama``). Here each
frame row is projected in a loop that LLVM vectorises, into a row-sized
scratch buffer, and a second scalar loop over that row updates the z-buffer,
the frame counts and the M_t row extremes, so every point is read once.

``atan2`` is Cephes' single-precision ``atanf`` (a degree-9 odd polynomial
after reduction to ``|a| <= tan(pi / 8)``), written without branches so that
it vectorises; its error is below 3e-7 rad, a ten-thousandth of a pixel of a
2048-wide panorama (libm's scalar ``atan2f`` measured 4x slower here).

Parallelism: frames are split into at most ``MAX_BLOCKS`` contiguous blocks,
one per thread, each with its own z-buffer and counts; the blocks are merged
by ``min`` and ``sum``, so the result does not depend on the thread count.

``@no_type_check`` keeps the test suite's jaxtyping import hook from wrapping
the kernels (Numba compiles plain functions only).
"""

import math
from typing import no_type_check

import numba
import numpy as np
from numba import njit, prange

import pastel_core.parallel  # noqa: F401  (the threading layer, before any kernel compiles)

F32 = np.float32
MAX_BLOCKS = 4  # per-block buffers cost 16 bytes per panorama pixel (64 MiB at 2048^2)
EMPTY_KEY = np.iinfo(np.int64).max
_HIGH_BINS = 1 << 15  # radix select: float bits >> 16 of positive floats, then the low 16 bits
_LOW_BINS = 1 << 16
_STAMP_MASK = np.int64(-1) << 32  # project_frames' zbuffers[..., 1]: last frame << 32 | count
_COUNT_MASK = np.int64(0xFFFFFFFF)


@njit(inline="always", nogil=True)
@no_type_check
def _atan2(y, x):
    """Cephes ``atanf`` extended to four quadrants, branch-free (vectorisable)."""
    ax, ay = abs(x), abs(y)
    big, small = max(ax, ay), min(ax, ay)
    a = small / big if big > 0 else F32(0.0)
    reduce = a > F32(0.41421356237309503)  # tan(pi / 8)
    a = (a - F32(1.0)) / (a + F32(1.0)) if reduce else a
    z = a * a
    poly = ((F32(8.05374449538e-2) * z - F32(1.38776856032e-1)) * z + F32(1.99777106478e-1)) * z
    r = (F32(0.7853981633974483) if reduce else F32(0.0)) + (poly - F32(3.33329491539e-1)) * z * a + a
    r = F32(1.5707963267948966) - r if ay > ax else r
    r = F32(3.141592653589793) - r if x < 0 else r
    return -r if y < 0 else r


def atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The kernels' ``atan2`` over float32 arrays (for tests against a reference)."""
    return _atan2_array(np.ascontiguousarray(y, F32).ravel(), np.ascontiguousarray(x, F32).ravel()).reshape(
        np.shape(y))


@njit(nogil=True, cache=True)
@no_type_check
def _atan2_array(y, x):
    out = np.empty_like(y)
    for i in range(y.shape[0]):
        out[i] = _atan2(y[i], x[i])
    return out


@njit(parallel=True, nogil=True, cache=True)
@no_type_check
def frame_far_sums(depth, u_pix, v_pix, near_fraction):
    """Per frame: drop the nearest ``int(near_fraction * n)`` of its ``n`` valid
    (> 0) pixels, exactly, and sum ``z * [u, v, 1]`` over the rest (float64).

    Ties at the threshold: the lowest pixel indices count as nearer (a stable
    sort's order), so the kept set is unique. The k-th smallest depth is found
    by a two-level radix select on the float bits (positive float32 bit
    patterns order like the floats). Returns ``sums [F, 3]``, ``kept [F]`` and
    the number of valid pixels ``valid [F]``.
    """
    num_frames, num_pix = depth.shape
    width = u_pix.shape[0]
    sums = np.zeros((num_frames, 3))
    kept = np.zeros(num_frames, np.int64)
    valid = np.zeros(num_frames, np.int64)
    for t in prange(num_frames):
        high = np.zeros(_HIGH_BINS, np.int32)
        low = np.zeros(_LOW_BINS, np.int32)
        bits = depth[t].view(np.int32)
        n = 0
        for j in range(num_pix):
            if depth[t, j] > 0:
                high[bits[j] >> 16] += 1
                n += 1
        k = int(near_fraction * n)
        thr_bits = np.int32(0)  # k == 0: keep every valid pixel (their bits are > 0)
        need = 0
        if k > 0:
            rank, b = k, 0
            while high[b] < rank:
                rank -= high[b]
                b += 1
            for j in range(num_pix):
                if depth[t, j] > 0 and (bits[j] >> 16) == b:
                    low[bits[j] & 0xFFFF] += 1
            lo = 0
            while low[lo] < rank:
                rank -= low[lo]
                lo += 1
            thr_bits = np.int32((b << 16) | lo)  # the k-th smallest valid depth
            # The k - rank depths below the threshold and `rank` of its ties are dropped;
            # the other ties are kept: the `need` highest-indexed ones.
            need = low[lo] - rank
        s_u = s_v = s_z = 0.0
        for r in range(num_pix // width - 1, -1, -1):
            v = v_pix[r]
            for c in range(width - 1, -1, -1):
                j = r * width + c
                bj = bits[j]
                keep = depth[t, j] > 0 and bj > thr_bits
                if not keep and need > 0 and bj == thr_bits:
                    keep = True
                    need -= 1
                if keep:
                    z = np.float64(depth[t, j])
                    s_u += z * u_pix[c]
                    s_v += z * v
                    s_z += z
        sums[t, 0], sums[t, 1], sums[t, 2] = s_u, s_v, s_z
        kept[t], valid[t] = n - k, n
    return sums, kept, valid


@njit(parallel=True, nogil=True, cache=True)
@no_type_check
def project_frames(depth, rgb, A, b, omega_min, omega_by_distance, u_pix, v_pix, pano_w, pano_h, zbuffers,
                   row_min, row_max, first_frame):
    """Project a chunk of frames into the panorama and update its buffers.

    Per frame t of the chunk and valid pixel j: ``p = z (A_t [u, v, 1]) + b_t``
    in the centred panorama frame; column ``floor((theta / 2 pi + 1/2) W)`` and
    row ``floor((1/2 - phi / pi) H)``, clamped into the image. The frames are
    split into ``len(zbuffers)`` contiguous blocks, one per thread, each with
    its own buffer ``zbuffers[blk]`` [P, 2]: the minimum key
    ``float_bits(|p|) << 32 | rgb24`` (the nearest point; equal distances go
    to the lower colour), and ``last frame << 32 | count`` (each pixel
    counted once per frame). Key and count share a cache line: as two
    arrays the scatter measured 25% slower. ``row_min/max[t]`` get each panorama row's extreme columns over
    frame t's points in Omega_R: ``z >= omega_min[t]``, or ``|p| >= omega_min[t]``
    with ``omega_by_distance``; ``W`` / ``-1`` where none. ``merge_blocks``
    combines the blocks.
    """
    num_frames, num_pix = depth.shape
    width, height = u_pix.shape[0], v_pix.shape[0]
    n_blocks = zbuffers.shape[0]
    u_scale, v_scale = F32(pano_w / (2 * math.pi)), F32(-pano_h / math.pi)
    u_off, v_off = F32(pano_w / 2), F32(pano_h / 2)
    per = (num_frames + n_blocks - 1) // n_blocks
    for blk in prange(n_blocks):
        zb = zbuffers[blk]
        cols = np.empty(width, np.int32)
        rows = np.empty(width, np.int32)
        dist_bits = np.empty(width, np.int64)
        omega_measure = np.empty(width, F32)
        for t in range(blk * per, min(num_frames, (blk + 1) * per)):
            a00, a01, a02 = A[t, 0, 0], A[t, 0, 1], A[t, 0, 2]
            a10, a11, a12 = A[t, 1, 0], A[t, 1, 1], A[t, 1, 2]
            a20, a21, a22 = A[t, 2, 0], A[t, 2, 1], A[t, 2, 2]
            b0, b1, b2 = b[t, 0], b[t, 1], b[t, 2]
            stamp = np.int64(first_frame + t) << 32
            om = omega_min[t]
            rmin, rmax = row_min[t], row_max[t]
            rmin[:] = pano_w
            rmax[:] = -1
            for r in range(height):
                v = v_pix[r]
                cx, cy, cz = a01 * v + a02, a11 * v + a12, a21 * v + a22
                o = r * width
                for c in range(width):  # vectorised: no branches, no scatter
                    zd, u = depth[t, o + c], u_pix[c]
                    x = zd * (a00 * u + cx) + b0
                    y = zd * (a10 * u + cy) + b1
                    z = zd * (a20 * u + cz) + b2
                    rho2 = x * x + y * y
                    rho = F32(math.sqrt(rho2))
                    dist = F32(math.sqrt(rho2 + z * z))
                    cols[c] = max(min(np.int32(u_off + u_scale * _atan2(y, x)), pano_w - 1), 0)
                    rows[c] = max(min(np.int32(v_off + v_scale * _atan2(z, rho)), pano_h - 1), 0)
                    dist_bits[c] = np.int64(dist.view(np.int32)) << 32
                    omega_measure[c] = dist if omega_by_distance else zd
                # Row extremes stay in registers while consecutive points share a panorama row
                # (updating row_min/max in memory per point made a store-to-load chain).
                cur, lo, hi = -1, pano_w, -1
                for c in range(width):
                    zd = depth[t, o + c]
                    if not zd > 0:  # invalid depth (0 or NaN)
                        continue
                    col, row = cols[c], rows[c]
                    idx = row * pano_w + col
                    key = dist_bits[c] | (np.int64(rgb[t, o + c, 0]) << 16) | (np.int64(rgb[t, o + c, 1]) << 8) \
                        | np.int64(rgb[t, o + c, 2])
                    zb[idx, 0] = min(key, zb[idx, 0])  # branch-free: the comparison mispredicts often
                    h = zb[idx, 1]
                    zb[idx, 1] = h if (h & _STAMP_MASK) == stamp else stamp | ((h & _COUNT_MASK) + 1)
                    if omega_measure[c] >= om:
                        if row != cur:
                            if cur >= 0:
                                rmin[cur], rmax[cur] = min(rmin[cur], lo), max(rmax[cur], hi)
                            cur, lo, hi = row, col, col
                        else:
                            lo, hi = min(lo, col), max(hi, col)
                if cur >= 0:
                    rmin[cur], rmax[cur] = min(rmin[cur], lo), max(rmax[cur], hi)


@njit(parallel=True, nogil=True, cache=True)
@no_type_check
def merge_blocks(zbuffers, rgb, distance_m, frame_count):
    """Combine ``project_frames``' blocks into the panorama's colour, distance to
    the centre (0 where unobserved) and frame count (saturating at 65535)."""
    n_blocks, num_pixels, _ = zbuffers.shape
    for i in prange(num_pixels):
        key = zbuffers[0, i, 0]
        count = zbuffers[0, i, 1] & _COUNT_MASK
        for blk in range(1, n_blocks):
            key = min(key, zbuffers[blk, i, 0])
            count += zbuffers[blk, i, 1] & _COUNT_MASK
        frame_count[i] = min(count, 65535)
        if key == EMPTY_KEY:
            distance_m[i] = 0.0
            rgb[i, 0] = rgb[i, 1] = rgb[i, 2] = 0
        else:
            distance_m[i] = np.int32(key >> 32).view(np.float32)
            rgb[i, 0], rgb[i, 1], rgb[i, 2] = (key >> 16) & 255, (key >> 8) & 255, key & 255


def new_zbuffers(num_frames: int, num_pixels: int) -> np.ndarray:
    """Empty per-block buffers for ``project_frames``: one block per thread, at most ``MAX_BLOCKS``."""
    n_blocks = max(1, min(numba.get_num_threads(), MAX_BLOCKS, num_frames))
    zbuffers = np.empty((n_blocks, num_pixels, 2), np.int64)
    zbuffers[..., 0] = EMPTY_KEY
    zbuffers[..., 1] = -1 << 32  # no frame yet, count 0
    return zbuffers


@njit(inline="always", nogil=True)
@no_type_check
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(parallel=True, nogil=True, cache=True)
@no_type_check
def row_extreme_hulls(row_min, row_max, hull_uv, hull_len):
    """Convex hull of each frame's points given by its rows' extreme columns
    (``row_max < 0``: no point in that row), by Andrew's monotone chain.

    The candidates (both extremes of every occupied row) come sorted by
    (row, column) already, so each hull is linear in the panorama height.
    Collinear points are dropped. ``hull_uv[t, :hull_len[t]]`` receives frame
    t's vertices as (column, row), counter-clockwise in (column, row) axes.
    """
    num_frames, height = row_min.shape
    for t in prange(num_frames):
        pts_c = np.empty(2 * height, np.int64)
        pts_r = np.empty(2 * height, np.int64)
        n = 0
        for r in range(height):
            if row_max[t, r] >= 0:
                pts_c[n], pts_r[n] = row_min[t, r], r
                n += 1
                if row_max[t, r] != row_min[t, r]:
                    pts_c[n], pts_r[n] = row_max[t, r], r
                    n += 1
        if n <= 2:
            for i in range(n):
                hull_uv[t, i, 0], hull_uv[t, i, 1] = pts_c[i], pts_r[i]
            hull_len[t] = n
            continue
        # Sorted by (row, column): chain over the primary axis `row`, the secondary `column`.
        hc = np.empty(2 * n, np.int64)
        hr = np.empty(2 * n, np.int64)
        k = 0
        for i in range(n):  # lower chain
            while k >= 2 and _cross(hr[k - 2], hc[k - 2], hr[k - 1], hc[k - 1], pts_r[i], pts_c[i]) <= 0:
                k -= 1
            hc[k], hr[k] = pts_c[i], pts_r[i]
            k += 1
        lower = k + 1
        for i in range(n - 2, -1, -1):  # upper chain
            while k >= lower and _cross(hr[k - 2], hc[k - 2], hr[k - 1], hc[k - 1], pts_r[i], pts_c[i]) <= 0:
                k -= 1
            hc[k], hr[k] = pts_c[i], pts_r[i]
            k += 1
        k -= 1  # the last point repeats the first
        for i in range(k):
            hull_uv[t, i, 0], hull_uv[t, i, 1] = hc[i], hr[i]
        hull_len[t] = k
