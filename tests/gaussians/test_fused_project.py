"""The fused projection against the torch projection, its reference: every output and every gradient, in
float64 and float32, with Gaussians behind the camera, off the image and past the Jacobian's clamp, two
cameras; the same bits whatever the thread count."""

import numba
import pytest
import torch

from pastel_core.errors import ConventionError
from pastel_core.gaussians.rasterize import rasterize
from pastel_core.gaussians.rasterize.fused_project import project_fused
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at

F64 = torch.float64
W, H = 40, 30


def _gaussians(n=400, seed=0, dtype=F64):
    gen = torch.Generator().manual_seed(seed)
    # spread wide: some behind the cameras, some far off-axis (the Jacobian's clamp), some off the image
    means = (torch.randn(n, 3, generator=gen, dtype=F64) * torch.tensor([2.5, 2.0, 2.5], dtype=F64)).to(dtype)
    quats = torch.randn(n, 4, generator=gen, dtype=F64).to(dtype)
    scales = (0.05 * torch.exp(0.6 * torch.randn(n, 3, generator=gen, dtype=F64))).to(dtype)
    opacities = torch.sigmoid(2 * torch.randn(n, generator=gen, dtype=F64)).to(dtype)
    return means, quats, scales, opacities


def _cameras(dtype=F64):
    eyes = torch.tensor([[0.0, 0.0, -4.0], [1.5, -0.5, -3.5]], dtype=F64)
    cams = look_at(eyes, torch.zeros(2, 3, dtype=F64), torch.tensor([[0.0, -1.0, 0.0]] * 2, dtype=F64))
    K = intrinsics_matrix(35.0, 33.0, (W - 1) / 2 + 0.7, (H - 1) / 2 - 0.4).to(F64).expand(2, 3, 3)
    return cams.to(dtype), K.to(dtype)


def _both(dtype=F64, seed=0):
    """(outputs, gradients) of both projections under the same random weights of their outputs."""
    results = []
    for fused in (True, False):
        means, quats, scales, opacities = (x.clone().requires_grad_(i < 3) for i, x in
                                           enumerate(_gaussians(seed=seed, dtype=dtype)))
        cams, K = _cameras(dtype)
        cams.requires_grad_()
        if fused:
            proj = project_fused(means, quats, scales, opacities, cams, K, W, H)
        else:
            proj = project_gaussians(means, covariance(quats, scales), opacities, cams, K, W, H)
        gen = torch.Generator().manual_seed(seed + 1)
        weights = [torch.randn(x.shape, generator=gen, dtype=F64).to(dtype) for x in (proj.means2d, proj.conics,
                                                                                      proj.depths)]
        vis = proj.visible.to(dtype)
        loss = ((proj.means2d * weights[0]).sum(-1) * vis).sum() + ((proj.conics * weights[1]).sum(-1) * vis).sum() \
            + (proj.depths * weights[2]).sum()
        loss.backward()
        results.append((proj, (means.grad, quats.grad, scales.grad, cams.grad)))
    return results


def test_every_output_and_gradient_agrees_with_the_torch_projection_in_float64():
    (fused, g_fused), (ref, g_ref) = _both()
    assert 0 < int(ref.visible.sum()) < ref.visible.numel()  # some in view, some culled
    assert torch.equal(fused.visible, ref.visible) and torch.equal(fused.radii, ref.radii)
    for a, b in ((fused.means2d, ref.means2d), (fused.conics, ref.conics), (fused.depths, ref.depths)):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-12)
    for name, a, b in zip(("means", "quats", "scales", "camera"), g_fused, g_ref, strict=True):
        torch.testing.assert_close(a, b, atol=1e-10, rtol=1e-10, msg=name)


def test_float32_agrees_with_the_reference_in_float64():
    (fused, g_fused), _ = _both(torch.float32, seed=3)
    _, (ref, g_ref) = _both(F64, seed=3)
    # a culling decision at a boundary may flip in float32; compare where both see the Gaussian
    both = ref.visible & fused.visible
    assert both.sum() > 0.95 * ref.visible.sum()
    torch.testing.assert_close(fused.means2d[both].double(), ref.means2d[both], atol=1e-3, rtol=1e-5)
    torch.testing.assert_close(fused.conics[both].double(), ref.conics[both], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(fused.depths.double(), ref.depths, atol=1e-5, rtol=1e-5)
    for a, b in zip(g_fused, g_ref, strict=True):
        assert a.dtype == torch.float32
        torch.testing.assert_close(a.double(), b, atol=1e-4 * float(b.abs().max()), rtol=0)


def test_the_same_bits_whatever_the_thread_count():
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _both(torch.float32, seed=5)[0]
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = _both(torch.float32, seed=5)[0]
    finally:
        numba.set_num_threads(before)
    assert all(torch.equal(a, b) for a, b in zip(one[1], many[1], strict=True))
    assert torch.equal(one[0].conics, many[0].conics)


def test_rasterize_takes_the_torch_projection_when_the_intrinsics_need_a_gradient():
    means, quats, scales, opacities = _gaussians(n=60, seed=7)
    cams, K = _cameras()
    K = K.clone().requires_grad_()
    out = rasterize(means, quats, scales, opacities, torch.rand(60, 3, dtype=F64), cams, K, W, H, backend="fused")
    out.rgb.sum().backward()
    assert K.grad is not None and K.grad.abs().sum() > 0


def test_a_zero_quaternion_is_refused():
    means, quats, scales, opacities = _gaussians(n=5)
    quats[2] = 0
    cams, K = _cameras()
    with pytest.raises(ConventionError, match="zero quaternion"):
        project_fused(means, quats, scales, opacities, cams, K, W, H)
