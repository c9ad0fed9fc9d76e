"""The SSIM term of the colour loss, as ``kornia.metrics.ssim`` defines it, fused in Numba on the CPU.

The definition is kornia's (and the 3DGS papers'): an 11-tap Gaussian window of sigma 1.5 applied as
two separable passes over a reflect-padded image, ``C1 = 0.01^2``, ``C2 = 0.03^2`` and ``1e-12`` added
to the denominator; the term is the mean of the SSIM map over pixels and channels.

Why not kornia itself: at 360x480, the loss terms took 92 ms of a 240 ms fit step, most of it
kornia's SSIM forward and backward, longer than the projection (``pastel bench scale``): kornia
runs each of the five blurred moments and their gradients as separate convolutions and
elementwise passes over full-size tensors. Here each row is blurred for all five moments at once,
tap by tap over contiguous memory, and the backward is the analytic gradient of the map through
the blur's adjoint (the filter transposed, what fell on the reflected border folded back onto its
source), also fused: 6-8 ms against kornia's 54-82 ms for a 360x480 RGB image, forward and
backward, side by side on 2 cores. What made the loops fast: constants in the images' dtype (a
float64 constant, or an integer literal times a float32, turns float32 arithmetic into float64);
each tap's loop over a view that starts at the tap (an offset inside the index ran 6x slower);
NumPy's error model (a division's zero check stops vectorisation); the per-row work in serial
kernels called from the parallel loops; the row sums of the map folded pairwise, not added one by
one. It agrees with kornia to 1e-12 in float64, in values
and gradients (``tests/fit/test_ssim.py``); CUDA tensors still go to kornia. Every sum is taken in a
fixed order (per row, pairwise; then over the rows), so the result does not depend on the thread
count.
The kernels carry ``no_type_check``: the test suite's run-time shape checks would otherwise wrap
them, and Numba cannot cache a wrapped function.
"""

import math
from typing import no_type_check

import kornia
import numpy as np
import torch
from numba import njit, prange
from torch import Tensor

import pastel_core.parallel  # noqa: F401  (Numba's threading layer, before the kernels compile)

WINDOW = 11
SIGMA = 1.5
C1, C2, EPS = 0.01**2, 0.03**2, 1e-12


def gaussian_window(dtype=np.float64) -> np.ndarray:
    """The normalised 11-tap Gaussian of sigma 1.5."""
    x = np.arange(WINDOW, dtype=np.float64) - WINDOW // 2
    w = np.exp(-(x**2) / (2 * SIGMA**2))
    return (w / w.sum()).astype(dtype)


@no_type_check
@njit(inline="always", nogil=True)
def _reflect(i, n):
    """Index ``i`` of a row of ``n`` reflected into range (torch's and kornia's ``reflect``: the edge is not
    repeated); ``n`` must exceed the window's half width."""
    if i < 0:
        return -i
    if i >= n:
        return 2 * (n - 1) - i
    return i


@no_type_check
@njit(inline="always", nogil=True)
def _pad_row(src, ch, half, out):
    """``out``: the flat row ``src`` (pixels of ``ch`` channels) reflect-padded by ``half`` pixels each side."""
    wd = len(src) // ch
    for t in range(wd * ch):  # the row itself, contiguous
        out[half * ch + t] = src[t]
    for q in range(half):  # the reflected pixels each side
        for c in range(ch):
            out[q * ch + c] = src[(half - q) * ch + c]
            out[(wd + half + q) * ch + c] = src[(wd - 2 - q) * ch + c]


@no_type_check
@njit(nogil=True, cache=True, error_model="numpy")
def _blur_row(pad, w, ch, out):
    """``out[t] = sum_k w[k] pad[t + k ch]``: one row of the horizontal pass, tap by tap (vectorised over t)."""
    n = len(out)
    for t in range(n):
        out[t] = 0
    for k in range(len(w)):
        src = pad[k * ch:k * ch + n]  # a view indexed from 0: with the offset in the index, the loop ran 6x slower
        wk = w[k]
        for t in range(n):
            out[t] += wk * src[t]


@no_type_check
@njit(nogil=True, cache=True, error_model="numpy")
def _horizontal_rows(x, y, w, ch, i, pad, prod, rows):
    """Row i of the horizontal pass of the five moments, into ``rows[:, i]`` (one thread's work: the loops
    vectorise here, outside the parallel loop)."""
    n = x.shape[1]
    half = len(w) // 2
    _pad_row(x[i], ch, half, pad)
    _blur_row(pad, w, ch, rows[0, i])
    _pad_row(y[i], ch, half, pad)
    _blur_row(pad, w, ch, rows[1, i])
    for q in range(3):
        a, b = (x[i], y[i]) if q == 2 else ((x[i], x[i]) if q == 0 else (y[i], y[i]))
        for t in range(n):
            prod[t] = a[t] * b[t]
        _pad_row(prod, ch, half, pad)
        _blur_row(pad, w, ch, rows[2 + q, i])


@no_type_check
@njit(nogil=True, cache=True, error_model="numpy")
def _vertical_rows(rows, w, i, out):
    """Row i of the vertical pass of the five moments."""
    _, h, n = rows.shape
    half = len(w) // 2
    for q in range(5):
        acc = out[q, i]
        for t in range(n):
            acc[t] = 0
        for k in range(len(w)):
            src = rows[q, _reflect(i + k - half, h)]
            wk = w[k]
            for t in range(n):
                acc[t] += wk * src[t]


@no_type_check
@njit(parallel=True, nogil=True, cache=True, error_model="numpy")
def _moments(x, y, w, ch, out):
    """``out[q, i]``: the blurred x, y, x^2, y^2 and xy (q = 0..4) of row i; rows are flat over pixels and
    channels ([H, W * C], contiguous), so each tap of each pass is one contiguous multiply-add."""
    h, n = x.shape
    half = len(w) // 2
    rows = np.empty((5, h, n), x.dtype)
    for i in prange(h):  # the row as int64, so that each row kernel compiles once (fused.composite_forward)
        _horizontal_rows(x, y, w, ch, np.int64(i), np.empty(n + 2 * half * ch, x.dtype), np.empty(n, x.dtype),
                         rows)
    for i in prange(h):
        _vertical_rows(rows, w, np.int64(i), out)


@no_type_check
@njit(inline="always", nogil=True)
def _terms(m, i, t, c1, c2):
    """The SSIM map's four factors at (row i, flat index t): numerator a b over denominator cc d."""
    m1, m2 = m[0, i, t], m[1, i, t]
    cov = m[4, i, t] - m1 * m2
    a = (m1 + m1) * m2 + c1  # x + x for 2 x: an integer literal would promote float32 to float64
    b = (cov + cov) + c2
    cc = m1 * m1 + m2 * m2 + c1
    d = (m[2, i, t] - m1 * m1) + (m[3, i, t] - m2 * m2) + c2
    return m1, m2, a, b, cc, d


@no_type_check
@njit(parallel=True, nogil=True, cache=True, error_model="numpy")
def _ssim_rows(m, c1, c2, eps, row_sums):
    """Per row, the sum of the SSIM map over its pixels and channels (``c1``, ``c2`` and ``eps`` in the images'
    dtype: a float64 constant would turn float32 arithmetic into float64)."""
    _, h, n = m.shape
    for i in prange(h):
        row_sums[i] = _ssim_row(m, np.int64(i), c1, c2, eps, np.empty(n, m.dtype))


@no_type_check
@njit(nogil=True, cache=True, error_model="numpy")
def _ssim_row(m, i, c1, c2, eps, buf):
    """Row i's sum of the SSIM map: the map into ``buf``, then its upper half folded onto its lower half until
    one value is left (a fixed order whose every fold vectorises)."""
    n = len(buf)
    for t in range(n):
        _, _, a, b, cc, d = _terms(m, i, t, c1, c2)
        buf[t] = (a * b) / (cc * d + eps)
    while n > 1:
        half = n // 2
        for t in range(half):
            buf[t] += buf[t + half]
        if n % 2:
            buf[0] += buf[n - 1]
        n = half
    return buf[0]


@no_type_check
@njit(nogil=True, cache=True, error_model="numpy")
def _map_partials(m, i, c1, c2, eps, scale, one, d_x, d_xx, d_xy):
    """Row i of ``scale`` times the SSIM map's partials with respect to blur(x), blur(x^2) and blur(xy)
    (``one``: 1 in the images' dtype)."""
    for t in range(len(d_x)):
        m1, m2, a, b, cc, d = _terms(m, i, t, c1, c2)
        inv = one / (cc * d + eps)
        q = a * b * inv * inv
        d_x[t] = scale * ((m2 + m2) * (b - a) * inv - (q + q) * m1 * (d - cc))
        d_xx[t] = scale * (-q * cc)
        d_xy[t] = scale * ((a + a) * inv)


@no_type_check
@njit(parallel=True, nogil=True, cache=True, error_model="numpy")
def _grad(x, y, m, w, ch, c1, c2, eps, scale, one, grad):
    """``grad``: ``scale`` d(sum of the SSIM map)/dx. The map's partials with respect to the blurred x, x^2 and
    xy, then the blur's adjoint (the vertical pass transposed, then the horizontal one, each folding what fell
    on reflected pixels back onto their sources), then the chain rule through x^2 and xy."""
    h, n = x.shape
    half = len(w) // 2
    parts = np.empty((3, h, n), x.dtype)
    for i in prange(h):
        _map_partials(m, np.int64(i), c1, c2, eps, scale, one, parts[0, i], parts[1, i], parts[2, i])
    # the vertical adjoint: row r gathers the taps that read it directly (as the forward pass, the window
    # being symmetric), then the few taps that read it through the reflected border are added, in a fixed order
    cols = np.empty((3, h, n), x.dtype)
    for r in prange(h):
        for p in range(3):
            acc = cols[p, r]
            for t in range(n):
                acc[t] = 0
            for k in range(len(w)):
                i = r + k - half
                if 0 <= i < h:
                    src = parts[p, i]
                    wk = w[k]
                    for t in range(n):
                        acc[t] += wk * src[t]
    for i in range(h):
        for k in range(len(w)):
            j = i + k - half
            if 0 <= j < h:
                continue
            dst = _reflect(j, h)
            wk = w[k]
            for p in range(3):
                for t in range(n):
                    cols[p, dst, t] += wk * parts[p, i, t]
    # the horizontal adjoint of a row: taps scattered into a padded row, the pads folded back
    for i in prange(h):
        pad = np.empty((3, n + 2 * half * ch), x.dtype)
        for p in range(3):
            acc = pad[p]
            for t in range(len(acc)):
                acc[t] = 0
            src = cols[p, i]
            for k in range(len(w)):
                dst = acc[k * ch:k * ch + n]
                wk = w[k]
                for t in range(n):
                    dst[t] += wk * src[t]
            wd = n // ch
            for q in range(half):  # padded pixel q stands for pixel half - q; padded wd + half + q for wd - 2 - q
                for c in range(ch):
                    acc[(2 * half - q) * ch + c] += acc[q * ch + c]
                    acc[(wd + half - 2 - q) * ch + c] += acc[(wd + half + q) * ch + c]
        for t in range(n):
            o = half * ch + t
            grad[i, t] = pad[0, o] + (x[i, t] + x[i, t]) * pad[1, o] + y[i, t] * pad[2, o]


class _FusedSSIM(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor, y: Tensor) -> Tensor:
        h, wd, ch = x.shape
        xa = x.detach().contiguous().numpy().reshape(h, wd * ch)
        ya = y.detach().contiguous().numpy().reshape(h, wd * ch)
        w = gaussian_window(xa.dtype)
        moments = np.empty((5, h, wd * ch), xa.dtype)
        _moments(xa, ya, w, ch, moments)
        rows = np.empty(h, np.float64)
        dtype = xa.dtype.type
        _ssim_rows(moments, dtype(C1), dtype(C2), dtype(EPS), rows)
        ctx.arrays = (xa, ya, moments, w, x.shape)
        return x.new_tensor(math.fsum(rows.tolist()) / xa.size)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out: Tensor):
        xa, ya, moments, w, shape = ctx.arrays
        grad = np.empty_like(xa)
        dtype = xa.dtype.type
        _grad(xa, ya, moments, w, shape[2], dtype(C1), dtype(C2), dtype(EPS), dtype(float(grad_out) / xa.size),
              dtype(1), grad)
        return torch.from_numpy(grad.reshape(shape)), None


def ssim_mean(x: Tensor, y: Tensor) -> Tensor:
    """Mean SSIM of two [H, W, C] images in [0, 1] (H and W above 5); differentiable in ``x`` only (``y`` is
    the target). CPU: the fused kernels; other devices: kornia."""
    if x.device.type != "cpu":
        return kornia.metrics.ssim(x.permute(2, 0, 1)[None], y.permute(2, 0, 1)[None], WINDOW).mean()
    if y.requires_grad:
        raise ValueError("ssim_mean: the target must not require a gradient")
    return _FusedSSIM.apply(x, y.to(x.dtype))
