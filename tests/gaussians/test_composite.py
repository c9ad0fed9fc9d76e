"""The tiled compositors (torch ops, and the fused Numba kernels) against the
dense reference: images, depth, alpha and gradients, on random scenes with
opaque layers (stops and the 0.999 clamp), several cameras, image sizes that
are not multiples of the tile, and small chunks; float64 ``gradcheck`` of
their analytic backwards."""

import functools
from pathlib import Path

import pytest
import torch

from pastel_core.gaussians.rasterize import rasterize
from pastel_core.gaussians.rasterize.composite import composite_tiles
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.reference import ALPHA_MAX, composite_dense
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at

F64 = torch.float64
BG = torch.tensor([0.1, 0.2, 0.3], dtype=F64)


def _scene(n=120, seed=0, opacity_scale=4.0, wall=8, wall_scale=0.4):
    """Random Gaussians (some with opacity above the 0.999 clamp) in front of ``wall`` large, nearly
    opaque layers around the optical axis, behind which pixels stop (T would fall to 1e-4)."""
    gen = torch.Generator().manual_seed(seed)
    means = torch.randn(n, 3, generator=gen, dtype=F64) * torch.tensor([0.8, 0.6, 0.5], dtype=F64)
    quats = torch.randn(n, 4, generator=gen, dtype=F64)
    log_scales = torch.log(torch.full((n, 3), 0.08, dtype=F64)) + 0.5 * torch.randn(n, 3, generator=gen, dtype=F64)
    logits = torch.randn(n, generator=gen, dtype=F64) * opacity_scale
    wall_means = torch.randn(wall, 3, generator=gen, dtype=F64) * 0.1 + torch.tensor([0.0, 0.0, 0.3], dtype=F64)
    wall_scales = torch.log(torch.full((wall, 3), wall_scale, dtype=F64)) + 0.1 * torch.randn(wall, 3, generator=gen,
                                                                                            dtype=F64)
    means, log_scales = torch.cat([means, wall_means]), torch.cat([log_scales, wall_scales])
    quats = torch.cat([quats, torch.randn(wall, 4, generator=gen, dtype=F64)])
    logits = torch.cat([logits, 4.0 + torch.rand(wall, generator=gen, dtype=F64)])
    colours = torch.rand(n + wall, 3, generator=gen, dtype=F64)
    return means, quats, log_scales, logits, colours


def _stopped_pixels(out) -> int:
    return int((1.0 - out.alpha.detach() < 2e-4).sum())


def _cameras(dtype=F64):
    eyes = torch.tensor([[0.0, 0.0, -4.0], [1.5, -0.5, -3.5]], dtype=dtype)
    return look_at(eyes, torch.zeros(2, 3, dtype=dtype), torch.tensor([[0.0, -1.0, 0.0]] * 2, dtype=dtype))


def _intrinsics(width, height, dtype=F64):
    return intrinsics_matrix(30.0 * width / 29, 30.0 * width / 29, (width - 1) / 2, (height - 1) / 2).to(dtype)


FUSED = functools.partial(composite_tiles, fused_kernels=True)
COMPOSITORS = pytest.mark.parametrize("compositor", [composite_tiles, FUSED], ids=["torch-ops", "fused"])


def _render(params, compositor, width=29, height=21, cams=None, **kw):
    means, quats, log_scales, logits, colours = params
    cams = _cameras(means.dtype) if cams is None else cams
    opac = torch.sigmoid(logits)
    K = _intrinsics(width, height, means.dtype).expand(len(cams), 3, 3)
    proj = project_gaussians(means, covariance(quats, torch.exp(log_scales)), opac, cams, K, width, height)
    return compositor(proj, opac, colours, width, height, BG.to(means.dtype), **kw)


@pytest.mark.parametrize(("tile", "chunk", "budget", "fused"),
                         [(8, 64, 1 << 19, False), (16, 5, 1 << 12, False), (4, 1, 64, False), (8, 3, 1, False),
                          (8, 64, 1 << 19, True), (16, 64, 1 << 19, True), (4, 64, 1 << 19, True),
                          (5, 64, 1 << 19, True)])
def test_tiles_equal_the_dense_reference(tile, chunk, budget, fused):
    params = _scene()
    dense = _render(params, composite_dense)
    tiled = _render(params, composite_tiles, tile=tile, chunk=chunk, budget=budget, fused_kernels=fused)
    assert _stopped_pixels(dense) > 20  # opaque enough for stops
    assert float(torch.sigmoid(params[3]).max()) > ALPHA_MAX  # and for the clamp
    for a, b in ((dense.rgb, tiled.rgb), (dense.depth, tiled.depth), (dense.alpha, tiled.alpha)):
        torch.testing.assert_close(b, a, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(("chunk", "fused"), [(7, False), (64, False), (64, True)])
def test_analytic_gradients_equal_autograd_through_the_dense_reference(chunk, fused):
    params = [p.requires_grad_() for p in _scene(n=60, seed=1)]
    cams = _cameras().requires_grad_()
    grads = []
    for compositor, kw in ((composite_dense, {}), (composite_tiles, {"chunk": chunk, "fused_kernels": fused})):
        for p in [*params, cams]:
            p.grad = None
        out = _render(params, compositor, cams=cams, **kw)
        assert _stopped_pixels(out) > 20
        (out.rgb.square().sum() + 0.1 * out.depth.sum() + out.alpha.sum()).backward()
        grads.append([p.grad.clone() for p in [*params, cams]])
    for a, b in zip(*grads, strict=True):
        assert a.abs().sum() > 0
        torch.testing.assert_close(b, a, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("fused", [False, True], ids=["torch-ops", "fused"])
def test_gradcheck_of_the_analytic_backward_in_float64(fused):
    # Small enough for finite differences; opaque layers make stops happen.
    params = [p.requires_grad_() for p in _scene(n=10, seed=3, opacity_scale=2.0, wall=6, wall_scale=0.8)]
    cams = _cameras()[:1].clone().requires_grad_()

    def render(means, quats, log_scales, logits, colours, cams):
        out = _render((means, quats, log_scales, logits, colours), composite_tiles, 10, 7, cams=cams, chunk=4,
                      fused_kernels=fused)
        return out.rgb, out.depth, out.alpha

    rgb, depth, alpha = render(*params, cams)
    assert int((1.0 - alpha.detach() < 2e-4).sum()) >= 3 and float(alpha.detach().min()) < 0.9
    assert torch.autograd.gradcheck(render, [*params, cams], eps=1e-6, atol=1e-5, rtol=1e-4)


def test_fused_float32_agrees_with_the_dense_reference_to_1e_5():
    """Images and every gradient, camera included, within 1e-5 of the float32 dense reference's scale (its
    largest magnitude), which is how far the float32 dense reference itself is from float64."""
    params = _scene(n=120, seed=7)
    cams = _cameras(torch.float32)
    results = []
    for backend in ("dense", "fused", "torch"):
        leaves = [p.float().requires_grad_() for p in params]
        cam = cams.clone().requires_grad_()
        means, quats, log_scales, logits, colours = leaves
        out = rasterize(means, quats, log_scales.exp(), torch.sigmoid(logits), colours, cam,
                        _intrinsics(40, 30, torch.float32).expand(2, 3, 3), 40, 30, backend=backend)
        (out.rgb.square().sum() + 0.1 * out.depth.sum() + out.alpha.sum()).backward()
        results.append([out.rgb, out.depth, out.alpha] + [x.grad for x in [*leaves, cam]])
    dense, fused, ops = results
    for a, b, c in zip(dense, fused, ops, strict=True):
        scale = float(a.detach().abs().max())
        assert scale > 0
        assert float((b - a).detach().abs().max()) <= 1e-5 * scale
        assert float((c - a).detach().abs().max()) <= 1e-5 * scale  # the torch-ops compositor as well


def test_float32_agrees_with_float64_and_per_camera_colours():
    params = _scene(n=200, seed=2)
    cams = _cameras()
    colours = torch.rand(2, len(params[0]), 3, generator=torch.Generator().manual_seed(5), dtype=F64)

    def run(dtype):
        means, quats, log_scales, logits, _ = (p.to(dtype) for p in params)
        K = _intrinsics(40, 30, dtype).expand(2, 3, 3)
        return [rasterize(means, quats, log_scales.exp(), torch.sigmoid(logits), colours.to(dtype), cams.to(dtype),
                          K, 40, 30, background=BG.to(dtype), backend=backend) for backend in ("torch", "fused")]

    (hi, hi_fused), (lo, lo_fused) = run(F64), run(torch.float32)
    torch.testing.assert_close(hi_fused.rgb, hi.rgb, atol=1e-10, rtol=1e-10)
    torch.testing.assert_close(lo_fused.rgb.double(), hi.rgb, atol=2e-5, rtol=0)
    torch.testing.assert_close(lo.rgb.double(), hi.rgb, atol=2e-5, rtol=0)
    torch.testing.assert_close(lo.alpha.double(), hi.alpha, atol=2e-5, rtol=0)
    dense = _render((*params[:4], colours), composite_dense, 40, 30, cams=cams)
    torch.testing.assert_close(hi.rgb, dense.rgb, atol=1e-10, rtol=1e-10)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_torch_backend_runs_on_cuda_and_matches_cpu():  # pragma: no cover - no GPU in CI
    params = [p.float() for p in _scene(n=300, seed=4)]
    cpu = _render(params, composite_tiles)
    gpu = _render([p.cuda() for p in params], composite_tiles, cams=_cameras(torch.float32).cuda())
    torch.testing.assert_close(gpu.rgb.cpu(), cpu.rgb.float(), atol=1e-5, rtol=1e-5)


def test_extra_colour_channels_composite_like_rgb():
    """D = 4 (RGB plus a flag, as the fit's dynamic-mask term uses): each channel equals its own render."""
    means, quats, log_scales, logits, colours = _scene(n=80, seed=6)
    flag = (torch.arange(len(means)) % 2).to(F64)[:, None]
    K = _intrinsics(29, 21).expand(2, 3, 3)
    args = (means, quats, log_scales.exp(), torch.sigmoid(logits))
    four = rasterize(*args, torch.cat([colours, flag], 1), _cameras(), K, 29, 21, backend="torch")
    rgb = rasterize(*args, colours, _cameras(), K, 29, 21, backend="torch")
    only_flag = rasterize(*args, flag, _cameras(), K, 29, 21, backend="dense")
    torch.testing.assert_close(four.rgb[..., :3], rgb.rgb, atol=1e-12, rtol=0)
    torch.testing.assert_close(four.rgb[..., 3:], only_flag.rgb, atol=1e-12, rtol=0)
    torch.testing.assert_close(four.depth, rgb.depth, atol=1e-12, rtol=0)


def test_gradcheck_through_rasterize_with_the_fused_backend():
    """The whole ``rasterize()`` (projection, binning, fused compositor, background) in float64, camera
    included, against finite differences."""
    params = [p.requires_grad_() for p in _scene(n=10, seed=3, opacity_scale=2.0, wall=6, wall_scale=0.8)]
    cams = _cameras()[:1].clone().requires_grad_()
    K = _intrinsics(10, 7)[None]

    def render(means, quats, log_scales, logits, colours, cams):
        out = rasterize(means, quats, log_scales.exp(), torch.sigmoid(logits), colours, cams, K, 10, 7,
                        background=BG, backend="fused")
        assert out.backend == "fused"
        return out.rgb, out.depth, out.alpha

    assert int((1.0 - render(*params, cams)[2].detach() < 2e-4).sum()) >= 3
    assert torch.autograd.gradcheck(render, [*params, cams], eps=1e-6, atol=1e-5, rtol=1e-4)


def test_the_float32_exponential_of_the_kernels():
    """``exp2_lanes`` (a polynomial in float32, so that it vectorises) against libm over the range the
    compositor evaluates, log2(1/255) - log2(e) .. 0 (within two of float32's ulps at 1), and numpy's own in
    float64."""
    import numba
    import numpy as np

    from pastel_core.gaussians.rasterize.fused import LOG2_E, LOG_ALPHA_MIN, exp2_lanes

    @numba.njit
    def apply(x):
        out = np.empty_like(x)
        for i in range(len(x)):
            out[i] = exp2_lanes(x[i])
        return out

    x = np.linspace((LOG_ALPHA_MIN - 1) * LOG2_E, 0.0, 100001)
    exact = np.exp2(x.astype(np.float32).astype(np.float64))
    assert np.max(np.abs(apply(x.astype(np.float32)) / exact - 1)) < 2 * 2.0**-23  # float32's ulp at 1: 1.2e-7
    assert np.max(np.abs(apply(x) / np.exp2(x) - 1)) < 1e-15


@pytest.mark.parametrize("backend", ["fused", "torch"])
def test_gaussians_of_opacity_zero_get_finite_gradients(backend):
    """A Gaussian whose opacity underflows to 0 (a logit far below zero) is culled: no gradient, and no NaN."""
    means, quats, log_scales, logits, colours = _scene(n=20, seed=8)
    logits = torch.cat([logits[:-2], torch.tensor([-1000.0, -1000.0], dtype=F64)]).float().requires_grad_()
    params = [p.float().requires_grad_() for p in (means, quats, log_scales, colours)]
    opacities = torch.sigmoid(logits)
    assert float(opacities[-1]) == 0.0
    out = rasterize(params[0], params[1], params[2].exp(), opacities, params[3], _cameras(torch.float32),
                    _intrinsics(29, 21, torch.float32).expand(2, 3, 3), 29, 21, backend=backend)
    (out.rgb.sum() + out.depth.sum()).backward()
    for p in [*params, logits]:
        assert torch.isfinite(p.grad).all()
    assert float(logits.grad[-2:].abs().sum()) == 0.0 and float(logits.grad.abs().sum()) > 0


def test_gaussians_behind_stopped_pixels_get_exactly_no_gradient():
    """Behind an opaque wall every pixel of a tile stops before the end of its list; the Gaussians there get
    a gradient of exactly 0, also when the allocator hands out memory that held NaN (the backward must not
    read pairs it never reached)."""
    import numpy as np

    gen = torch.Generator().manual_seed(9)
    n_wall, n_hidden = 6, 40  # six wide, nearly opaque layers, one behind the other
    wall = torch.tensor([[0.0, 0.0, 0.5]]) + torch.arange(n_wall)[:, None] * torch.tensor([[0.0, 0.0, 0.01]])
    hidden = torch.randn(n_hidden, 3, generator=gen) * torch.tensor([0.1, 0.1, 0.05]) + torch.tensor([0.0, 0.0, 2.0])
    means = torch.cat([wall, hidden]).requires_grad_()
    scales = torch.cat([torch.full((n_wall, 3), 3.0), torch.full((n_hidden, 3), 0.05)])
    opacities = torch.cat([torch.full((n_wall,), 0.995), torch.full((n_hidden,), 0.8)])
    quats = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).expand(n_wall + n_hidden, 4)
    colours = torch.rand(n_wall + n_hidden, 3, generator=gen).requires_grad_()
    cam = look_at(torch.tensor([[0.0, 0.0, -3.0]]), torch.zeros(1, 3), torch.tensor([[0.0, -1.0, 0.0]]))
    for _ in range(20):  # used, NaN-filled memory of many sizes back to the allocator
        junk = [np.full(size, np.nan) for size in range(16, 4096, 16)]
        del junk
        means.grad = colours.grad = None
        out = rasterize(means, quats, scales, opacities, colours, cam, _intrinsics(32, 24, torch.float32)[None],
                        32, 24, backend="fused")
        # every pixel composites one layer (alpha up to 0.995) and stops before the next, which would take its
        # transmittance below 1e-4: none reaches the hidden Gaussians
        assert float(out.alpha.min()) > 0.99
        (out.rgb.sum() + out.depth.sum()).backward()
        assert torch.isfinite(means.grad).all() and torch.isfinite(colours.grad).all()
        assert float(means.grad[n_wall:].abs().sum()) == 0.0 and float(colours.grad[n_wall:].abs().sum()) == 0.0


@pytest.mark.e2e
def test_compiled_and_cached_kernels_compute_the_same_bits(tmp_path):
    """A process that compiles the fused kernels (projection, compositor, and the fit's SSIM) and one that loads
    them from Numba's cache render and differentiate bit for bit alike (fast-math flags broke this; a resumed
    run must equal an uninterrupted one). In the long tier: compiling every kernel in a fresh process takes
    about 45 s on 2 cores."""
    import os
    import subprocess
    import sys

    code = (
        "import hashlib, torch\n"
        "from tests.gaussians.test_composite import _scene, _cameras, _intrinsics\n"
        "from pastel_core.fit.ssim import ssim_mean\n"
        "from pastel_core.gaussians.rasterize import rasterize\n"
        "leaves = [p.float().requires_grad_() for p in _scene(n=150, seed=10)]\n"
        "means, quats, log_scales, logits, colours = leaves\n"
        "out = rasterize(means, quats, log_scales.exp(), torch.sigmoid(logits), colours, _cameras(torch.float32),\n"
        "                _intrinsics(40, 30, torch.float32).expand(2, 3, 3), 40, 30, backend='fused')\n"
        "ssim = ssim_mean(out.rgb[0], torch.linspace(0, 1, 40 * 30 * 3).reshape(30, 40, 3))\n"
        "(out.rgb.square().sum() + out.depth.sum() + out.alpha.sum() + ssim).backward()\n"
        "h = hashlib.sha256()\n"
        "for t in [out.rgb, out.depth, out.alpha] + [p.grad for p in leaves]:\n"
        "    h.update(t.detach().numpy().tobytes())\n"
        "print(h.hexdigest())\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    root = Path(__file__).resolve().parents[2]
    run = lambda: subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True,  # noqa: E731
                                 text=True, check=True).stdout.split()[-1]
    compiled, cached = run(), run()
    assert any((tmp_path / "numba").rglob("*.nbc"))  # the second process did load the kernels
    assert compiled == cached
