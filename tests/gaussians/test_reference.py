"""The projection and the CPU backends (the dense reference, the tiled torch
backend and the fused one) on analytic cases: the reference every fast
backend is tested against must itself be right, and the fast ones must be
right on their own."""

import math

import pytest
import torch

from pastel_core.gaussians.rasterize import rasterize
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.reference import T_STOP
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import axis_angle_to_rotmat, rotmat_to_quat

F64 = torch.float64
W, H, F = 33, 25, 40.0
K = intrinsics_matrix(F, F, (W - 1) / 2, (H - 1) / 2).to(F64)[None]
EYE = torch.eye(4, dtype=F64)[None]
IDENTITY_Q = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=F64)
BACKENDS = pytest.mark.parametrize("backend", ["dense", "torch", "fused"])


def _render(means, scale, opac, colours, backend, width=W, height=H, background=None):
    n = len(means)
    return rasterize(means, IDENTITY_Q.expand(n, 4), torch.full((n, 3), scale, dtype=F64), opac, colours, EYE, K,
                     width, height, background=background, backend=backend)


def test_covariance_is_r_s_s_r_transposed():
    axis_angle = torch.tensor([[0.3, -0.5, 0.8]], dtype=F64)
    rot = axis_angle_to_rotmat(axis_angle)
    q = rotmat_to_quat(rot) * 3.0  # not normalised: covariance() normalises
    s = torch.tensor([[0.1, 0.5, 2.0]], dtype=F64)
    expected = rot @ torch.diag(s[0] ** 2) @ rot.transpose(-1, -2)
    torch.testing.assert_close(covariance(q, s), expected)


@BACKENDS
def test_an_isotropic_gaussian_on_the_axis_projects_analytically(backend):
    z, s, o = 4.0, 0.05, 0.8
    means = torch.tensor([[0.0, 0.0, z]], dtype=F64)
    cov = covariance(IDENTITY_Q, torch.full((1, 3), s, dtype=F64))
    proj = project_gaussians(means, cov, torch.tensor([o], dtype=F64), EYE, K, W, H)
    var2d = (F * s / z) ** 2 + 0.3
    torch.testing.assert_close(proj.means2d[0, 0], K[0, :2, 2])
    torch.testing.assert_close(proj.conics[0, 0], torch.tensor([1 / var2d, 0.0, 1 / var2d], dtype=F64))
    extend = min(3.33, math.sqrt(2 * math.log(255 * o)))
    assert proj.radii[0, 0].tolist() == [math.ceil(extend * math.sqrt(var2d))] * 2
    out = _render(means, s, torch.tensor([o], dtype=F64), torch.tensor([[1.0, 0.5, 0.25]], dtype=F64), backend)
    centre = (H - 1) // 2, (W - 1) // 2
    assert float(out.alpha[0][centre]) == pytest.approx(o)
    for dx in (1, 2):  # pixels right of the centre
        assert float(out.alpha[0][centre[0], centre[1] + dx]) == pytest.approx(o * math.exp(-0.5 * dx**2 / var2d))
    assert o * math.exp(-0.5 * 9 / var2d) < 1 / 255 and float(out.alpha[0][centre[0], centre[1] + 3]) == 0.0
    assert float(out.depth[0][centre]) == pytest.approx(z)
    torch.testing.assert_close(out.rgb[0][centre], torch.tensor([1.0, 0.5, 0.25], dtype=F64) * o)


def test_culling_near_plane_low_opacity_and_off_image():
    means = torch.tensor([[0.0, 0.0, 0.005], [0.0, 0.0, 3.0], [50.0, 0.0, 3.0], [0.0, 0.0, 3.0]], dtype=F64)
    cov = covariance(IDENTITY_Q.expand(4, 4), torch.full((4, 3), 0.05, dtype=F64))
    opac = torch.tensor([0.9, 0.9, 0.9, 0.5 / 255], dtype=F64)
    proj = project_gaussians(means, cov, opac, EYE, K, W, H)
    assert proj.visible[0].tolist() == [False, True, False, False]
    assert (proj.radii[0, [0, 2, 3]] == 0).all()


@BACKENDS
def test_front_to_back_order_and_the_exclusive_stop(backend):
    # A red Gaussian in front of a green one (listed second), both nearly opaque.
    means = torch.tensor([[0.0, 0.0, 5.0], [0.0, 0.0, 2.0]], dtype=F64)
    opac = torch.tensor([0.99, 0.99], dtype=F64)
    colours = torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], dtype=F64)
    out = _render(means, 0.2, opac, colours, backend)
    centre = (H - 1) // 2, (W - 1) // 2
    rgb = out.rgb[0][centre]
    assert float(rgb[0]) == pytest.approx(0.99) and float(rgb[1]) == pytest.approx(0.01 * 0.99)
    # Twenty opaque layers: compositing stops before T would fall to 1e-4, so alpha stays below 1 - 1e-4.
    n = 20
    means = torch.stack([torch.zeros(n, dtype=F64), torch.zeros(n, dtype=F64), torch.linspace(2, 4, n, dtype=F64)], -1)
    opac = torch.full((n,), 0.9, dtype=F64)
    colours = torch.linspace(0, 1, n, dtype=F64)[:, None].expand(n, 3)
    out = _render(means, 0.3, opac, colours, backend)
    a = float(out.alpha[0][centre])
    assert 1 - a > T_STOP and a == pytest.approx(1 - 0.1**3)  # 0.1^4 = 1e-4 is not > 1e-4: the fourth stops
    expected = sum(0.9 * 0.1**k * float(colours[k, 0]) for k in range(3))  # only the first three composited
    assert float(out.rgb[0][centre][0]) == pytest.approx(expected)
    assert float(out.depth[0][centre]) == pytest.approx(sum(0.9 * 0.1**k * float(means[k, 2]) for k in range(3)) / a)


@BACKENDS
def test_background_and_gradients_flow_to_every_parameter(backend):
    gen = torch.Generator().manual_seed(0)
    n = 6
    means = (torch.randn(n, 3, generator=gen, dtype=F64) * 0.3 + torch.tensor([0.0, 0.0, 3.0], dtype=F64))
    quats = torch.randn(n, 4, generator=gen, dtype=F64)
    log_scales = torch.log(torch.full((n, 3), 0.1, dtype=F64)) + 0.2 * torch.randn(n, 3, generator=gen, dtype=F64)
    logits = torch.randn(n, generator=gen, dtype=F64)
    colours = torch.rand(n, 3, generator=gen, dtype=F64)
    params = [p.requires_grad_() for p in (means, quats, log_scales, logits, colours)]
    bg = torch.tensor([0.2, 0.3, 0.4], dtype=F64)

    def render(means, quats, log_scales, logits, colours):
        out = rasterize(means, quats, torch.exp(log_scales), torch.sigmoid(logits), colours, EYE, K, 12, 9,
                        background=bg, backend=backend)
        return out.rgb.sum() + out.depth.sum() * 0.01

    loss = render(*params)
    loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in params)
    assert torch.autograd.gradcheck(render, params, eps=1e-6, atol=1e-5)
    empty = rasterize(means[:0], quats[:0], log_scales[:0].exp(), logits[:0], colours[:0], EYE, K, 4, 3,
                      background=bg, backend=backend)
    torch.testing.assert_close(empty.rgb, bg.expand(1, 3, 4, 3))
    assert not empty.alpha.detach().any() and not empty.depth.detach().any()
