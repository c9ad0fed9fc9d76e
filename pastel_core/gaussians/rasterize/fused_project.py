"""The projection of the ``fused`` backend: ``project.covariance`` and ``project.project_gaussians`` in one
Numba kernel per direction, the same math (gsplat 1.5.3's, in pastel's pixels), as a torch autograd function.

Why: at 360x480 the projection's forward and backward took 36-51 ms of a 206-243 ms fit step with 40k-60k
Gaussians (``pastel bench scale``), as long as half the compositor, because it is about 50 small torch ops
and their autograd graph per step; per Gaussian it is a few hundred FLOP. Here each (camera, Gaussian)
is one iteration: the forward recomputes nothing the backward needs (the backward recomputes the
intermediates from the inputs), and the backward is the analytic chain through the conic's inverse, the
EWA Jacobian (its clamp included), the camera rotation, the covariance ``(R S)(R S)^T`` and the
quaternion's normalisation. The torch projection stays the reference: the two agree to 1e-12 in float64
in every output and every gradient (``tests/gaussians/test_fused_project.py``). The camera's gradient sums
over the Gaussians in fixed chunks, then over the chunks in order, so it does not depend on the thread
count. Intrinsics that need a gradient take the torch projection (``render.rasterize``).
"""

import math
from typing import no_type_check

import numpy as np
import torch
from numba import njit, prange
from torch import Tensor

import pastel_core.parallel  # noqa: F401  (Numba's threading layer, before the kernels compile)
from pastel_core.errors import ConventionError
from pastel_core.gaussians.rasterize.project import ALPHA_MIN, EXTEND_MAX, FOV_CLAMP, Projected

CHUNKS = 64  # Gaussians are split into this many chunks for the camera's gradient (fixed: determinism)


@no_type_check
@njit(inline="always", nogil=True)
def _rotation(qw, qx, qy, qz):
    """The rotation of the normalised quaternion, row-major, and the norm."""
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / norm, qx / norm, qy / norm, qz / norm
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), norm


@no_type_check
@njit(inline="always", nogil=True)
def _world_covariance(quats, scales, n, r, m, cov):
    """``cov = (R S)(R S)^T`` of Gaussian n (3x3, row-major), with ``r = R`` and ``m = R S``; returns the
    quaternion's norm."""
    rot, norm = _rotation(quats[n, 0], quats[n, 1], quats[n, 2], quats[n, 3])
    for i in range(9):
        r[i] = rot[i]
    for i in range(3):
        for j in range(3):
            m[3 * i + j] = r[3 * i + j] * scales[n, j]
    for i in range(3):
        for j in range(3):
            cov[3 * i + j] = m[3 * i] * m[3 * j] + m[3 * i + 1] * m[3 * j + 1] + m[3 * i + 2] * m[3 * j + 2]
    return norm


@no_type_check
@njit(inline="always", nogil=True)
def _camera_quantities(means, cov, rot, trans, kp, limits, c, n, mc, wc, covc):
    """Per (camera, Gaussian): the camera-space centre ``mc``, its covariance ``covc`` (``wc``: scratch), and
    the clamp state and the Jacobian's entries."""
    fx, fy = kp[c, 0], kp[c, 1]
    for i in range(3):
        mc[i] = rot[c, i, 0] * means[n, 0] + rot[c, i, 1] * means[n, 1] + rot[c, i, 2] * means[n, 2] + trans[c, i]
    for i in range(3):  # W cov
        for j in range(3):
            wc[3 * i + j] = rot[c, i, 0] * cov[j] + rot[c, i, 1] * cov[3 + j] + rot[c, i, 2] * cov[6 + j]
    for i in range(3):  # W cov W^T
        for j in range(3):
            covc[3 * i + j] = wc[3 * i] * rot[c, j, 0] + wc[3 * i + 1] * rot[c, j, 1] + wc[3 * i + 2] * rot[c, j, 2]
    z = mc[2]
    sz = z if z > 0 else 1.0
    lxn, lxp, lyn, lyp = limits[c, 0], limits[c, 1], limits[c, 2], limits[c, 3]
    ux, uy = mc[0] / sz, mc[1] / sz
    cux, cuy = min(max(ux, -lxn), lxp), min(max(uy, -lyn), lyp)
    inside_x, inside_y = -lxn <= ux <= lxp, -lyn <= uy <= lyp
    tx, ty = cux * sz, cuy * sz
    j00, j02 = fx / sz, -fx * tx / (sz * sz)
    j11, j12 = fy / sz, -fy * ty / (sz * sz)
    return sz, tx, ty, inside_x, inside_y, j00, j02, j11, j12


@no_type_check
@njit(nogil=True, cache=True)
def _clamp_limits(kp, width, height):
    """Per camera, in float64: how far x / z and y / z may go left, right, up and down before the Jacobian is
    clamped (gsplat's 1.3x the field of view)."""
    limits = np.empty((kp.shape[0], 4))
    for c in range(kp.shape[0]):
        fx, fy, cx, cy = kp[c, 0], kp[c, 1], kp[c, 2], kp[c, 3]
        tan_x, tan_y = width / (2 * fx), height / (2 * fy)
        limits[c, 0] = (cx + 0.5) / fx + (FOV_CLAMP - 1) * tan_x
        limits[c, 1] = (width - cx - 0.5) / fx + (FOV_CLAMP - 1) * tan_x
        limits[c, 2] = (cy + 0.5) / fy + (FOV_CLAMP - 1) * tan_y
        limits[c, 3] = (height - cy - 0.5) / fy + (FOV_CLAMP - 1) * tan_y
    return limits


@no_type_check
@njit(inline="always", nogil=True)
def _screen_covariance(covc, j00, j02, j11, j12, eps2d):
    """``J covc J^T + eps2d I`` with J = [[j00, 0, j02], [0, j11, j12]]: (a, b, c) and ``T = J covc``."""
    t0 = (j00 * covc[0] + j02 * covc[6], j00 * covc[1] + j02 * covc[7], j00 * covc[2] + j02 * covc[8])
    t1 = (j11 * covc[3] + j12 * covc[6], j11 * covc[4] + j12 * covc[7], j11 * covc[5] + j12 * covc[8])
    a = t0[0] * j00 + t0[2] * j02 + eps2d
    b = t0[1] * j11 + t0[2] * j12
    cc = t1[1] * j11 + t1[2] * j12 + eps2d
    return a, b, cc


@no_type_check
@njit(parallel=True, nogil=True, cache=True)
def project_forward(means, quats, scales, opacities, rot, trans, kp, width, height, near, far, eps2d,
                    means2d, conics, depths, radii, visible):
    num_cams, num = depths.shape
    per_chunk = (num + CHUNKS - 1) // CHUNKS
    limits = _clamp_limits(kp, width, height)
    for chunk in prange(CHUNKS):
        _project_chunk(means, quats, scales, opacities, rot, trans, kp, limits, width, height, near, far, eps2d,
                       chunk * per_chunk, min(num, (chunk + 1) * per_chunk), means2d, conics, depths, radii, visible)


@no_type_check
@njit(nogil=True, cache=True)
def _project_chunk(means, quats, scales, opacities, rot, trans, kp, limits, width, height, near, far, eps2d, n0, n1,
                   means2d, conics, depths, radii, visible):
    """Gaussians n0 .. n1 - 1 (one thread's; the helpers inline here, outside the parallel loop)."""
    num_cams = depths.shape[0]
    r, m, cov, mc, wc, covc = np.empty(9), np.empty(9), np.empty(9), np.empty(3), np.empty(9), np.empty(9)
    for n in range(n0, n1):
        _world_covariance(quats, scales, n, r, m, cov)
        o = opacities[n]
        extend = min(math.sqrt(2 * math.log(max(255.0 * o, 1.0))), EXTEND_MAX)
        for c in range(num_cams):
            sz, _, _, _, _, j00, j02, j11, j12 = _camera_quantities(means, cov, rot, trans, kp, limits, c, n, mc, wc,
                                                                     covc)
            a, b, cc = _screen_covariance(covc, j00, j02, j11, j12, eps2d)
            det = a * cc - b * b
            sdet = det if det > 0 else 1.0
            conics[c, n, 0], conics[c, n, 1], conics[c, n, 2] = cc / sdet, -b / sdet, a / sdet
            u = kp[c, 0] * mc[0] / sz + kp[c, 2]
            v = kp[c, 1] * mc[1] / sz + kp[c, 3]
            means2d[c, n, 0], means2d[c, n, 1] = u, v
            depths[c, n] = mc[2]
            rx = math.ceil(extend * math.sqrt(max(a, 0.0)))
            ry = math.ceil(extend * math.sqrt(max(cc, 0.0)))
            on_image = u + rx > -0.5 and u - rx < width - 0.5 and v + ry > -0.5 and v - ry < height - 0.5
            vis = near < mc[2] < far and det > 0 and o >= ALPHA_MIN and on_image and rx > 0 and ry > 0
            visible[c, n] = vis
            radii[c, n, 0], radii[c, n, 1] = (rx, ry) if vis else (0, 0)


@no_type_check
@njit(parallel=True, nogil=True, cache=True)
def project_backward(means, quats, scales, rot, trans, kp, width, height, eps2d, g_means2d, g_conics, g_depths,
                     g_means, g_quats, g_scales, g_rot, g_trans):
    """Gradients of the Gaussians' means, quaternions and scales, and per chunk of Gaussians of the cameras'
    rotations and translations (``g_rot``: [CHUNKS, C, 3, 3], ``g_trans``: [CHUNKS, C, 3])."""
    num_cams, num = g_depths.shape
    per_chunk = (num + CHUNKS - 1) // CHUNKS
    limits = _clamp_limits(kp, width, height)
    for chunk in prange(CHUNKS):  # the chunk as int64: one compile (fused.composite_forward)
        _backward_chunk(means, quats, scales, rot, trans, kp, limits, eps2d, g_means2d, g_conics, g_depths,
                        g_means, g_quats, g_scales, g_rot, g_trans, np.int64(chunk), chunk * per_chunk,
                        min(num, (chunk + 1) * per_chunk))


@no_type_check
@njit(nogil=True, cache=True)
def _backward_chunk(means, quats, scales, rot, trans, kp, limits, eps2d, g_means2d, g_conics, g_depths,
                    g_means, g_quats, g_scales, g_rot, g_trans, chunk, n0, n1):
    """Gaussians n0 .. n1 - 1 (one thread's; the helpers inline here, outside the parallel loop)."""
    num_cams = g_depths.shape[0]
    r, m, cov, mc, wc, covc = np.empty(9), np.empty(9), np.empty(9), np.empty(3), np.empty(9), np.empty(9)
    g_cov, g_mean, gj, g_covc = np.empty(9), np.empty(3), np.empty(6), np.empty(9)
    g_j, g_mc, g_r, g_t = np.empty(6), np.empty(3), np.empty(9), np.empty(9)
    for n in range(n0, n1):
        norm = _world_covariance(quats, scales, n, r, m, cov)
        g_cov[:] = 0  # dL / d cov (world), summed over the cameras
        g_mean[:] = 0
        for c in range(num_cams):
            fx, fy = kp[c, 0], kp[c, 1]
            sz, tx, ty, in_x, in_y, j00, j02, j11, j12 = _camera_quantities(
                means, cov, rot, trans, kp, limits, c, n, mc, wc, covc)
            a, b, cc = _screen_covariance(covc, j00, j02, j11, j12, eps2d)
            det = a * cc - b * b
            # conic -> screen covariance (a, b, c)
            gA, gB, gC = g_conics[c, n, 0], g_conics[c, n, 1], g_conics[c, n, 2]
            if det > 0:
                ia, ib, ic = cc / det, -b / det, a / det  # the inverse [[ia, ib], [ib, ic]]
                h00, h01, h11 = gA, 0.5 * gB, gC  # dL/d inverse as a symmetric matrix
                # dL/dS = -I H I
                p00, p01 = ia * h00 + ib * h01, ia * h01 + ib * h11
                p10, p11 = ib * h00 + ic * h01, ib * h01 + ic * h11
                ga = -(p00 * ia + p01 * ib)
                gb2 = -(p00 * ib + p01 * ic)  # the (0, 1) element of dL/dS
                gc = -(p10 * ib + p11 * ic)
            else:  # conics = (c, -b, a): culled, but the same graph as the reference
                ga, gb2, gc = gC, -0.5 * gB, gA
            # S = J covc J^T: dL/dcovc = J^T G J, dL/dJ = 2 G J covc (G symmetric: [[ga, gb2], [gb2, gc]])
            jr0 = (j00, 0.0, j02)
            jr1 = (0.0, j11, j12)
            # gj: the rows of G J
            for k in range(3):
                gj[k] = ga * jr0[k] + gb2 * jr1[k]
                gj[3 + k] = gb2 * jr0[k] + gc * jr1[k]
            for i in range(3):
                for k in range(3):
                    g_covc[3 * i + k] = jr0[i] * gj[k] + jr1[i] * gj[3 + k]
            # g_j: 2 G J covc
            for row in range(2):
                for k in range(3):
                    g_j[3 * row + k] = 2 * (gj[3 * row] * covc[k] + gj[3 * row + 1] * covc[3 + k]
                                            + gj[3 * row + 2] * covc[6 + k])
            gj00, gj02, gj11, gj12 = g_j[0], g_j[2], g_j[4], g_j[5]
            # J's entries -> the camera-space centre (through safe z and the clamped tx, ty)
            g_mc[:] = 0
            gu, gv = g_means2d[c, n, 0], g_means2d[c, n, 1]
            g_sz = 0.0
            g_sz += -gj00 * fx / (sz * sz) - gj11 * fy / (sz * sz)
            g_tx, g_ty = -gj02 * fx / (sz * sz), -gj12 * fy / (sz * sz)
            g_sz += 2 * gj02 * fx * tx / (sz * sz * sz) + 2 * gj12 * fy * ty / (sz * sz * sz)
            # tx = clamp(x / sz) sz
            if in_x:
                g_mc[0] += g_tx
            else:
                g_sz += g_tx * (tx / sz)
            if in_y:
                g_mc[1] += g_ty
            else:
                g_sz += g_ty * (ty / sz)
            # means2d = f x / sz + c
            g_mc[0] += gu * fx / sz
            g_mc[1] += gv * fy / sz
            g_sz += -(gu * fx * mc[0] + gv * fy * mc[1]) / (sz * sz)
            if mc[2] > 0:
                g_mc[2] += g_sz
            g_mc[2] += g_depths[c, n]
            # covc = W cov W^T: dL/dcov = W^T G_covc W, by way of T = G_covc W; mc = W mean + t
            for p in range(3):
                for k in range(3):
                    g_t[3 * p + k] = (g_covc[3 * p] * rot[c, 0, k] + g_covc[3 * p + 1] * rot[c, 1, k]
                                      + g_covc[3 * p + 2] * rot[c, 2, k])
            for i in range(3):
                for k in range(3):
                    g_cov[3 * i + k] += rot[c, 0, i] * g_t[k] + rot[c, 1, i] * g_t[3 + k] + rot[c, 2, i] * g_t[6 + k]
                g_mean[i] += rot[c, 0, i] * g_mc[0] + rot[c, 1, i] * g_mc[1] + rot[c, 2, i] * g_mc[2]
            # dL/dW = 2 G_covc (W cov) + g_mc mean^T (G_covc symmetric; W cov is wc, from _camera_quantities)
            for i in range(3):
                for k in range(3):
                    acc = g_covc[3 * i] * wc[k] + g_covc[3 * i + 1] * wc[3 + k] + g_covc[3 * i + 2] * wc[6 + k]
                    g_rot[chunk, c, i, k] += 2 * acc + g_mc[i] * means[n, k]
                g_trans[chunk, c, i] += g_mc[i]
        for i in range(3):
            g_means[n, i] = g_mean[i]
        # cov = M M^T, M = R diag(s): dL/dM = (G + G^T) M, then dL/dR = dL/dM diag(s), dL/ds_k = sum_i dL/dM_ik R_ik
        g_scales[n, :] = 0
        for i in range(3):
            for k in range(3):
                g_m = 0.0
                for p in range(3):
                    g_m += (g_cov[3 * i + p] + g_cov[3 * p + i]) * m[3 * p + k]
                g_r[3 * i + k] = g_m * scales[n, k]
                g_scales[n, k] += g_m * r[3 * i + k]
        # R of the normalised quaternion (w, x, y, z), then the normalisation
        w, x, y, z = quats[n, 0] / norm, quats[n, 1] / norm, quats[n, 2] / norm, quats[n, 3] / norm
        gw = 2 * (-z * g_r[1] + y * g_r[2] + z * g_r[3] - x * g_r[5] - y * g_r[6] + x * g_r[7])
        gx = 2 * (y * g_r[1] + z * g_r[2] + y * g_r[3] - 2 * x * g_r[4] - w * g_r[5] + z * g_r[6]
                  + w * g_r[7] - 2 * x * g_r[8])
        gy = 2 * (-2 * y * g_r[0] + x * g_r[1] + w * g_r[2] + x * g_r[3] + z * g_r[5] - w * g_r[6]
                  + z * g_r[7] - 2 * y * g_r[8])
        gz = 2 * (-2 * z * g_r[0] - w * g_r[1] + x * g_r[2] + w * g_r[3] - 2 * z * g_r[4] + y * g_r[5]
                  + x * g_r[6] + y * g_r[7])
        dot = gw * w + gx * x + gy * y + gz * z
        g_quats[n, 0] = (gw - w * dot) / norm
        g_quats[n, 1] = (gx - x * dot) / norm
        g_quats[n, 2] = (gy - y * dot) / norm
        g_quats[n, 3] = (gz - z * dot) / norm


def _numpy(x: Tensor) -> np.ndarray:
    return x.detach().contiguous().numpy()


@no_type_check
@njit(nogil=True, cache=True)
def _zero_quaternion(quats):
    """Whether some quaternion's squared norm, as the kernels compute it, is 0 (100 us in torch ops at 10k
    Gaussians, a twentieth of the projection)."""
    for n in range(quats.shape[0]):
        qw, qx, qy, qz = quats[n, 0], quats[n, 1], quats[n, 2], quats[n, 3]
        if qw * qw + qx * qx + qy * qy + qz * qz == 0:
            return True
    return False


class _Project(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means, quats, scales, cam_from_world, K, opacities, width, height, near, far, eps2d):
        num_cams, num = cam_from_world.shape[0], means.shape[0]
        dtype = means.dtype
        arrays = (_numpy(means), _numpy(quats), _numpy(scales), _numpy(cam_from_world[:, :3, :3]),
                  _numpy(cam_from_world[:, :3, 3]), _numpy(K[:, [0, 1, 0, 1], [0, 1, 2, 2]]))
        out = (torch.empty(num_cams, num, 2, dtype=dtype), torch.empty(num_cams, num, 3, dtype=dtype),
               torch.empty(num_cams, num, dtype=dtype), torch.empty(num_cams, num, 2, dtype=torch.int32),
               torch.empty(num_cams, num, dtype=torch.bool))
        project_forward(*arrays[:3], _numpy(opacities), *arrays[3:], width, height, near, far, eps2d,
                        *(o.numpy() for o in out))
        ctx.arrays, ctx.size = arrays, (width, height, eps2d)
        ctx.mark_non_differentiable(out[3], out[4])
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g_means2d, g_conics, g_depths, _g_radii, _g_visible):
        means, quats, scales, rot, trans, kp = ctx.arrays
        width, height, eps2d = ctx.size
        num_cams, dtype = rot.shape[0], means.dtype
        grads = (np.empty_like(means), np.empty_like(quats), np.empty_like(scales),
                 np.zeros((CHUNKS, num_cams, 3, 3), dtype), np.zeros((CHUNKS, num_cams, 3), dtype))
        zeros = lambda g, shape: np.zeros(shape, dtype) if g is None else _numpy(g)  # noqa: E731
        project_backward(means, quats, scales, rot, trans, kp, width, height, eps2d,
                         zeros(g_means2d, (num_cams, len(means), 2)), zeros(g_conics, (num_cams, len(means), 3)),
                         zeros(g_depths, (num_cams, len(means))), *grads)
        g_cam = np.zeros((num_cams, 4, 4), dtype)
        g_cam[:, :3, :3] = grads[3].sum(0)
        g_cam[:, :3, 3] = grads[4].sum(0)
        g_means, g_quats, g_scales = (torch.from_numpy(g) for g in grads[:3])
        return (g_means, g_quats, g_scales, torch.from_numpy(g_cam),
                None, None, None, None, None, None, None)


def project_fused(means: Tensor, quats_wxyz: Tensor, scales: Tensor, opacities: Tensor, cam_from_world: Tensor,
                  K: Tensor, width: int, height: int, near: float = 0.01, far: float = 1e10,
                  eps2d: float = 0.3) -> Projected:
    """``project_gaussians(means, covariance(quats, scales), ...)`` by the fused kernels (CPU tensors; the
    intrinsics get no gradient)."""
    if _zero_quaternion(_numpy(quats_wxyz)):
        raise ConventionError("zero quaternion has no rotation")
    means2d, conics, depths, radii, visible = _Project.apply(means, quats_wxyz, scales, cam_from_world, K.detach(),
                                                             opacities.detach(), width, height, near, far, eps2d)
    return Projected(means2d, conics, depths, radii, visible)
