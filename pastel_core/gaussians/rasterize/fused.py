"""The fused CPU compositor (Numba) of the ``fused`` backend, the CPU default:
after the binning (``fused_bins``), forward and backward of every tile in one kernel each,
parallel over tiles (the ``torch`` backend's op-by-op compositor of
``composite.py`` stays as the reference and the CUDA path without gsplat).

Why not torch ops: the op-by-op compositor makes about twenty passes over
every evaluated (pixel, Gaussian) pair and stored 4 bytes per pair for the
backward; here each pair is evaluated in registers, once forward and once
backward, and nothing per pair is stored: per pixel, the forward keeps its
final transmittance and the index after the last Gaussian it composited, and
the backward walks the list back to front from there, as the 3DGS paper's
CUDA rasterizer does (``T_before = T_after / (1 - alpha)``, with
``1 - alpha >= 0.001``).

The rules are the tiled compositor's (gsplat 1.5.3): ``alpha = min(0.999,
exp(E))`` with ``E = Q . (1, u, v, u^2, u v, v^2)`` the pair's log-alpha
quadratic in pixel coordinates relative to the tile centre, skipped below
1/255; a pixel stops before the first Gaussian that would take its
transmittance to <= 1e-4; no gradient through a clamped alpha.

Vectorisation: the loops run over a tile's pixels for one Gaussian at a
time (64 lanes for 8x8 tiles), branch-free, so that LLVM turns them into SIMD
code. The exponent is evaluated in base 2 (its coefficients times log2(e),
once per pair), ``alpha = 2 ** (E log2(e))``: ``exp2_lanes`` below in float32
(a polynomial that vectorises, where libm's scalar ``expf`` would not; base 2
needs no Cody-Waite reduction) and numpy's ``exp2`` in float64 (the tests
compare float64 runs with the dense reference to 1e-10). Transmittance,
suffix sums and accumulators stay in the input's precision.
"""

import math
from typing import no_type_check

import numba
import numpy as np
from llvmlite import ir
from numba import njit, prange
from numba.extending import intrinsic, overload

import pastel_core.parallel  # noqa: F401  (the threading layer, before any kernel compiles)
from pastel_core.gaussians.rasterize.project import ALPHA_MIN
from pastel_core.gaussians.rasterize.reference import ALPHA_MAX, T_STOP

LOG_ALPHA_MIN = math.log(ALPHA_MIN)
LOG_ALPHA_MAX = math.log(ALPHA_MAX)
LOG2_E = 1.0 / math.log(2.0)
DEPTH_ALPHA_MIN = 1e-10  # depth = sum w z / max(alpha, this), as the other backends' ``clamp_min``
# No fast-math flags: with reassociation or FMA contraction allowed, the code Numba compiles in a process and
# the code it loads from its cache gave different roundings (a resumed run would then differ from an
# uninterrupted one); IEEE arithmetic makes every build compute the same bits. The fused multiply-adds (the
# exponential's, and the backward's g . f and suffix sum) are written out (``_fma``), so every build fuses the
# same ones. The pixel loops still vectorise (they carry no dependence from pixel to pixel); the sums over a
# tile's pixels in the backward do not.
_FAST = False
_ALIVE_CHECK = 16  # Gaussians between checks whether a tile's pixels have all stopped


def constants(dtype: np.dtype) -> np.ndarray:
    """The compositor's constants in the kernels' dtype (a float64 literal would promote float32 lanes), the
    exponents in base 2: log2(1/255) - log2(e) (the floor of the exponent), log2(1/255), log2(0.999), 0.999,
    the stop 1e-4, 0, 1, 1/2, log2(e), and the alpha below which the depth's divisor is clamped (1e-10)."""
    return np.array([(LOG_ALPHA_MIN - 1) * LOG2_E, LOG_ALPHA_MIN * LOG2_E, LOG_ALPHA_MAX * LOG2_E, ALPHA_MAX,
                     T_STOP, 0.0, 1.0, 0.5, LOG2_E, DEPTH_ALPHA_MIN], dtype)


@intrinsic
def _pow2_of_integral(typingctx, n):
    """``2 ** n`` for a float32 ``n`` that holds an integer in [-126, 127]: ``(n + 127) << 23`` read as a float,
    the exponent field set directly (LLVM vectorises the conversion, shift and bit cast; a ``view`` would not)."""
    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        biased = builder.add(builder.fptosi(args[0], i32), ir.Constant(i32, 127))
        return builder.bitcast(builder.shl(biased, ir.Constant(i32, 23)), ir.FloatType())
    return numba.types.float32(numba.types.float32), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    """``a b + c`` rounded once (LLVM's ``fma``, whatever the CPU: its instruction, else libm's ``fma``)."""
    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return a(a, a, a), codegen


@no_type_check
def exp2_lanes(x):  # pragma: no cover - replaced by the overload inside kernels
    """``2 ** x`` for ``x`` in [log2(1/255) - log2(e), 0] (what the compositor evaluates), vectorisable."""
    return 2.0**x


@overload(exp2_lanes, inline="always")
@no_type_check
def _exp2_lanes(x):
    if isinstance(x, numba.types.Float) and x.bitwidth == 32:
        # 2^r on [-1/2, 1/2] by a degree-5 polynomial: 1 exactly, then each coefficient fitted to the relative
        # error (least squares reweighted towards minimax, at Chebyshev nodes) and rounded to float32 before the
        # next is fitted. Its error there, evaluated in float32: 1.5e-7, under two of float32's ulps at 1; the
        # degree-7 Taylor polynomial it replaces was 7e-8 and took 5-8% longer in each compositing kernel.
        c0, c1, c2, c3, c4, c5 = (np.float32(c) for c in (1.0, 0.6931470036506653, 0.24022245407104492,
                                                          0.055507078766822815, 0.009671361185610294,
                                                          0.0013270896160975099))

        @no_type_check
        def exp2_32(x):
            # x = n + r with n = round(x) in [-9, 0] and |r| <= 1/2 exact; 2^r by the polynomial (Horner with
            # fused multiply-adds); 2^n written into the exponent field (an exact scaling).
            n = np.floor(x + np.float32(0.5))
            r = x - n
            p = _fma(_fma(_fma(_fma(_fma(c5, r, c4), r, c3), r, c2), r, c1), r, c0)
            return p * _pow2_of_integral(n)
        return exp2_32
    return no_type_check(lambda x: np.exp2(x))


@njit(inline="always", nogil=True)
@no_type_check
def _alpha(log2_a, consts):
    """min(0.999, 2 ** log2_a), 0 below 1/255."""
    floor, lo, amax, zero = consts[0], consts[1], consts[3], consts[5]
    a = min(exp2_lanes(max(min(log2_a, zero), floor)), amax)
    return a if log2_a >= lo else zero


@njit(nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
@no_type_check
def _tile_forward(i, means2d, conics, log_opacity, feat, start, gaussian, tile, tiles_x, per_image, width, height,
                  consts, rgb, depth, alpha, t_final, last, px, py, trans, alive, count, acc, weight0, weight1):
    """Tile ``i`` of ``composite_forward``; the rest are its scratch arrays (one tile's pixels).

    Two pairs per pass over the pixels: their exponentials are independent, so the two chains overlap, and
    each pixel's state is loaded and stored once per two pairs (1.4x faster than one pair per pass on this
    project's CPU benchmark). The pixel's arithmetic is the same, in the same order, as one pair at a time.
    """
    num_pix, num_feat = t_final.shape[1], feat.shape[2]
    t_stop, zero, one, half, log2_e, eps = consts[4], consts[5], consts[6], consts[7], consts[8], consts[9]
    half_log2_e = half * log2_e
    s, e = start[i], start[i + 1]
    cam = i // per_image
    ox, oy = ((i % per_image) % tiles_x) * tile, ((i % per_image) // tiles_x) * tile
    for p in range(num_pix):
        px[p], py[p] = ox + p % tile, oy + p // tile
        inside = px[p] < width and py[p] < height
        alive[p] = one if inside else zero
        trans[p] = one if inside else zero
        count[p] = zero
    acc[:, :] = zero
    for k in range(s, e, 2):
        k1 = min(k + 1, e - 1)
        second = one if k + 1 < e else zero  # else the list ended: k1 repeats k and is switched off
        g0, g1 = gaussian[k], gaussian[k1]
        # the exponents in base 2: their coefficients times log2(e)
        mx0, my0, log_o0 = means2d[cam, g0, 0], means2d[cam, g0, 1], log_opacity[g0] * log2_e
        ha0, cb0, hc0 = conics[cam, g0, 0] * half_log2_e, conics[cam, g0, 1] * log2_e, conics[cam, g0, 2] * half_log2_e
        mx1, my1, log_o1 = means2d[cam, g1, 0], means2d[cam, g1, 1], log_opacity[g1] * log2_e
        ha1, cb1, hc1 = conics[cam, g1, 0] * half_log2_e, conics[cam, g1, 1] * log2_e, conics[cam, g1, 2] * half_log2_e
        # The alphas first, into the weights' arrays, then the compositing: two loops with fewer live constants
        # each than one (the exponential's and the compositing's spilled from the vector registers).
        for p in range(num_pix):
            dx0, dy0 = px[p] - mx0, py[p] - my0
            weight0[p] = _alpha(log_o0 - (ha0 * dx0 * dx0 + hc0 * dy0 * dy0 + cb0 * dx0 * dy0), consts)
            dx1, dy1 = px[p] - mx1, py[p] - my1
            weight1[p] = _alpha(log_o1 - (ha1 * dx1 * dx1 + hc1 * dy1 * dy1 + cb1 * dx1 * dy1), consts)
        for p in range(num_pix):
            a0, a1 = weight0[p], weight1[p]
            # Masked by arithmetic, every store unconditional: "x if take else x[p]" compiles to masked stores
            # (vmaskmovps), which cost AMD's CPUs more than the rest of the loop (the kernel took 2.4x as
            # long). Multiplying by on = 1 or 0 gives the same bits as the selects: t (1 - a 1) = t (1 - a).
            t = trans[p]
            on0 = one if (alive[p] > zero) & (t * (one - a0) > t_stop) else zero
            weight0[p] = (a0 * t) * on0
            t = t * (one - a0 * on0)
            on1 = (one if (on0 > zero) & (t * (one - a1) > t_stop) else zero) * second
            weight1[p] = (a1 * t) * on1
            trans[p] = t * (one - a1 * on1)
            alive[p] = on1 if second > zero else on0
            # A pixel composites every pair until it stops, and none after: the count gives its last one
            # (exact in float32 up to 2^24 pairs a tile).
            count[p] += on0 + on1
        for c in range(num_feat):
            fc0, fc1 = feat[cam, g0, c], feat[cam, g1, c]
            for p in range(num_pix):
                acc[c, p] = (acc[c, p] + weight0[p] * fc0) + weight1[p] * fc1
        if (k - s) % _ALIVE_CHECK == _ALIVE_CHECK - 2:
            any_alive = zero
            for p in range(num_pix):
                any_alive += alive[p]
            if any_alive == zero:
                break
    for p in range(num_pix):
        t_final[i, p] = trans[p]
        last[i, p] = s + np.int32(count[p])
        x, y = ox + p % tile, oy + p // tile
        if x < width and y < height:
            for c in range(num_feat - 2):
                rgb[cam, y, x, c] = acc[c, p]
            a = acc[num_feat - 1, p]
            alpha[cam, y, x] = a
            depth[cam, y, x] = acc[num_feat - 2, p] / max(a, eps)


@njit(parallel=True, nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
@no_type_check
def composite_forward(means2d, conics, log_opacity, feat, start, gaussian, tile, tiles_x, per_image, width, height,
                      consts, rgb, depth, alpha, t_final, last):
    """Per tile ``i`` (pairs ``start[i]:start[i + 1]``, front to back) and its pixel ``p`` at (x, y) of camera
    ``cam``, with ``s_c = sum w feat[cam, g, c]`` over the pairs: the colour ``rgb[cam, y, x, c] = s_c`` for
    all but the last two feature channels, ``alpha[cam, y, x]`` the last one's (its feature is 1) and
    ``depth[cam, y, x]`` the one before (sum w z) over ``max(alpha, 1e-10)``: three contiguous images, which the
    losses then read without a copy and whose gradients need no scatter into a stacked image. And
    ``t_final[i, p]`` and ``last[i, p]`` (one past the last pair composited) for the backward."""
    (num_tiles, num_pix), num_feat = t_final.shape, feat.shape[2]
    dtype = means2d.dtype
    for i in prange(num_tiles):
        # The index as int64: prange's is int64 where Numba types this function and uint64 in the parallel
        # loop it builds, and the tile kernel would compile for both (its first compile took twice as long).
        _tile_forward(np.int64(i), means2d, conics, log_opacity, feat, start, gaussian, tile, tiles_x, per_image,
                      width, height, consts, rgb, depth, alpha, t_final, last, np.empty(num_pix, dtype),
                      np.empty(num_pix, dtype), np.empty(num_pix, dtype), np.empty(num_pix, dtype),
                      np.empty(num_pix, dtype), np.empty((num_feat, num_pix), dtype), np.empty(num_pix, dtype),
                      np.empty(num_pix, dtype))


@njit(nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
@no_type_check
def _tile_backward(i, means2d, conics, log_opacity, feat, start, gaussian, tile, tiles_x, per_image, consts,
                   t_final, last, g_rgb, g_depth, g_alpha, depth, alpha, pair_grad, px, py, trans, later, grad_e,
                   weight, composited, g, lanes, features, f_pair, alpha_pair):
    """Tile ``i`` of ``composite_backward``. Scratch: per pixel (padded to ``4 q``, ``q = lanes.shape[1]``; the
    padding composites nothing, so adds exact zeros), ``lanes`` [6 + F - 1, q], the per-lane partial sums, and
    ``f_pair`` [F] and ``alpha_pair`` [4 q], the current pair's features and alphas; ``features`` is
    ``composite_backward``'s."""
    num_pix, (height, width), num_feat = t_final.shape[1], depth.shape[1:], len(features)  # known at compile time
    hi, zero, one, half, log2_e, eps = consts[2], consts[5], consts[6], consts[7], consts[8], consts[9]
    half_log2_e = half * log2_e
    s = start[i]
    end = s
    for p in range(num_pix):
        end = max(end, last[i, p])
    pair_grad[end:start[i + 1]] = zero  # behind every pixel's stop: no gradient
    if end == s:
        return
    q = lanes.shape[1]
    cam = i // per_image
    ox, oy = ((i % per_image) % tiles_x) * tile, ((i % per_image) // tiles_x) * tile
    for p in range(4 * q):
        inside = p < num_pix
        x, y = ox + p % tile, oy + p // tile
        px[p], py[p] = x, y
        trans[p] = t_final[i, p] if inside else one
        composited[p] = last[i, p] if inside else s
        later[p] = zero
        in_image = inside and x < width and y < height
        for c in range(num_feat - 2):
            g[c, p] = g_rgb[cam, y, x, c] if in_image else zero
        # depth = (sum w z) / max(alpha, eps): its gradient to the two sums (none through the clamp)
        a = alpha[cam, y, x] if in_image else one
        g_d = g_depth[cam, y, x] if in_image else zero
        g[num_feat - 2, p] = g_d / max(a, eps)
        g_a = g_alpha[cam, y, x] if in_image else zero
        g[num_feat - 1, p] = g_a - g_d * depth[cam, y, x] / a if in_image and a >= eps else g_a
    for k in range(end - 1, s - 1, -1):
        n = gaussian[k]
        k32 = np.int32(k)
        mx, my, log_o = means2d[cam, n, 0], means2d[cam, n, 1], log_opacity[n] * log2_e
        ca, cb, cc = conics[cam, n, 0], conics[cam, n, 1], conics[cam, n, 2]
        ha, cb2, hc = ca * half_log2_e, cb * log2_e, cc * half_log2_e  # the exponent in base 2
        for c in range(num_feat):
            f_pair[c] = feat[cam, n, c]
        # The alphas first (evaluated everywhere, then masked: a conditional load would not vectorise), then the
        # gradients: two loops with fewer live constants each than one, 9% faster. ``grad_e`` holds whether
        # alpha was below the clamp until the second loop writes the gradient.
        for p in range(4 * q):
            dx, dy = px[p] - mx, py[p] - my
            log_a = log_o - (ha * dx * dx + hc * dy * dy + cb2 * dx * dy)
            a = _alpha(log_a, consts)
            alpha_pair[p] = a if k32 < composited[p] else zero
            grad_e[p] = one if log_a < hi else zero
        for p in range(4 * q):
            g_dot_f = zero
            for c in range(num_feat):  # unrolled: its count is a constant of the compiled kernel
                g_dot_f = _fma(g[c, p], f_pair[c], g_dot_f)
            a = alpha_pair[p]
            one_minus = one - a
            t_before = trans[p] / one_minus
            w = a * t_before
            # dL/dE = alpha dL/dalpha = w (g . f) - later alpha / (1 - alpha); none through the clamp
            de = _fma(w, g_dot_f, -(later[p] * a / one_minus))
            grad_e[p] = de if grad_e[p] > zero else zero
            weight[p] = w
            later[p] = _fma(w, g_dot_f, later[p])
            trans[p] = t_before
        # E = log o - (a dx^2 / 2 + c dy^2 / 2 + b dx dy), dx = pixel x - mean x. The sums over the pixels, in a
        # fixed order that vectorises without reassociation: lane j adds pixels j, j + q, j + 2q, j + 3q
        # elementwise, then the lanes are summed pairwise.
        for j in range(q):
            e0, e1, e2, e3 = grad_e[j], grad_e[j + q], grad_e[j + 2 * q], grad_e[j + 3 * q]
            x0, x1, x2, x3 = px[j] - mx, px[j + q] - mx, px[j + 2 * q] - mx, px[j + 3 * q] - mx
            y0, y1, y2, y3 = py[j] - my, py[j + q] - my, py[j + 2 * q] - my, py[j + 3 * q] - my
            lanes[0, j] = (e0 + e1) + (e2 + e3)
            lanes[1, j] = (e0 * x0 + e1 * x1) + (e2 * x2 + e3 * x3)
            lanes[2, j] = (e0 * y0 + e1 * y1) + (e2 * y2 + e3 * y3)
            lanes[3, j] = (e0 * x0 * x0 + e1 * x1 * x1) + (e2 * x2 * x2 + e3 * x3 * x3)
            lanes[4, j] = (e0 * x0 * y0 + e1 * x1 * y1) + (e2 * x2 * y2 + e3 * x3 * y3)
            lanes[5, j] = (e0 * y0 * y0 + e1 * y1 * y1) + (e2 * y2 * y2 + e3 * y3 * y3)
        for c in range(num_feat - 1):
            for j in range(q):
                lanes[6 + c, j] = ((weight[j] * g[c, j] + weight[j + q] * g[c, j + q])
                                   + (weight[j + 2 * q] * g[c, j + 2 * q] + weight[j + 3 * q] * g[c, j + 3 * q]))
        _sum_lanes(lanes)
        s_x, s_y = lanes[1, 0], lanes[2, 0]
        pair_grad[k, 0] = ca * s_x + cb * s_y
        pair_grad[k, 1] = cc * s_y + cb * s_x
        pair_grad[k, 2] = -half * lanes[3, 0]
        pair_grad[k, 3] = -lanes[4, 0]
        pair_grad[k, 4] = -half * lanes[5, 0]
        pair_grad[k, 5] = lanes[0, 0]
        for c in range(num_feat - 1):
            pair_grad[k, 6 + c] = lanes[6 + c, 0]


@njit(nogil=True, cache=True, fastmath=_FAST)
@no_type_check
def _sum_lanes(lanes):
    """Each row's sum into its column 0, pairwise in a fixed order (written out for 16 lanes, 8x8 tiles)."""
    rows, q = lanes.shape
    if q == 16:
        for r in range(rows):
            x = lanes[r]
            lanes[r, 0] = ((((x[0] + x[8]) + (x[4] + x[12])) + ((x[2] + x[10]) + (x[6] + x[14])))
                           + (((x[1] + x[9]) + (x[5] + x[13])) + ((x[3] + x[11]) + (x[7] + x[15]))))
        return
    h = q
    while h > 1:
        half = h // 2
        for r in range(rows):
            for j in range(half):
                lanes[r, j] += lanes[r, j + half]
            if h % 2:
                lanes[r, 0] += lanes[r, h - 1]
        h = half


@njit(parallel=True, nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
@no_type_check
def composite_backward(means2d, conics, log_opacity, feat, start, gaussian, tile, tiles_x, per_image, consts,
                       t_final, last, g_rgb, g_depth, g_alpha, depth, alpha, pair_grad, features):
    """Per pair ``k``, from the gradients of ``composite_forward``'s colour, depth and alpha (and the depth and
    alpha it gave): ``pair_grad[k]`` = dL/d(mean x, mean y, conic a, b, c, log opacity) and dL/df for the first
    F - 1 feature channels (the last, the ones, has none); every row is written (``pair_grad`` may come
    uninitialised). ``features``: F zeros (``feature_tuple``), whose length makes the feature count a constant
    of the compiled kernel (one compile per count): the sum g . f then unrolls inside the vectorised pixel loop,
    7% faster than a loop over the features around it."""
    (num_tiles, num_pix), num_feat = t_final.shape, feat.shape[2]
    dtype = means2d.dtype
    q = (num_pix + 3) // 4
    for i in prange(num_tiles):
        _tile_backward(np.int64(i), means2d, conics, log_opacity, feat, start, gaussian, tile, tiles_x, per_image,
                       consts, t_final, last, g_rgb, g_depth, g_alpha, depth, alpha, pair_grad,
                       np.empty(4 * q, dtype), np.empty(4 * q, dtype), np.empty(4 * q, dtype),
                       np.empty(4 * q, dtype), np.empty(4 * q, dtype), np.empty(4 * q, dtype),
                       np.empty(4 * q, np.int32), np.empty((num_feat, 4 * q), dtype),
                       np.empty((5 + num_feat, q), dtype), features, np.empty(num_feat, dtype),
                       np.empty(4 * q, dtype))


def feature_tuple(num_feat: int) -> tuple:
    """``composite_backward``'s ``features`` argument for ``num_feat`` feature channels."""
    return (0,) * num_feat


@njit(nogil=True, cache=True)
@no_type_check
def scatter_pair_grads(pair_grad, start, gaussian, per_image, out):
    """Sums the pairs' gradients into their Gaussians' ``out`` [C, N, 5 + F] (the columns of ``pair_grad``, per
    camera), pair by pair in order (deterministic). One contiguous row a pair: a third faster than four arrays."""
    num_tiles, cols = len(start) - 1, out.shape[2]
    for i in range(num_tiles):
        cam = i // per_image
        for k in range(start[i], start[i + 1]):
            n = gaussian[k]
            for c in range(cols):
                out[cam, n, c] += pair_grad[k, c]
