"""``rasterize``: backend choice, input checks, SH colours, and (with a GPU)
the gsplat backend against the torch backend, images and gradients."""

import time

import pytest
import torch
from jaxtyping import TypeCheckError

from pastel_core.errors import BackendError, ShapeError
from pastel_core.gaussians.rasterize import rasterize, select_backend
from pastel_core.gaussians.rasterize.gsplat_backend import gsplat_available
from pastel_core.gaussians.rasterize.render import _check_shapes
from pastel_core.gaussians.rasterize.sh import sh_to_rgb
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import camera_centers, look_at
from tests.helpers.production import error_without_type_hooks


def _scene(n=300, seed=0, device="cpu", sh_degree=None):
    gen = torch.Generator().manual_seed(seed)
    means = torch.randn(n, 3, generator=gen) * torch.tensor([1.0, 0.8, 0.5])
    quats = torch.randn(n, 4, generator=gen)
    scales = torch.exp(torch.log(torch.full((n, 3), 0.05)) + 0.4 * torch.randn(n, 3, generator=gen))
    opac = torch.sigmoid(torch.randn(n, generator=gen) * 2)
    colours = torch.rand(n, 3, generator=gen) if sh_degree is None else torch.randn(n, (sh_degree + 1) ** 2, 3,
                                                                                     generator=gen) * 0.3
    cams = look_at(torch.tensor([[0.0, 0.0, -4.0], [1.0, 0.5, -3.8]]), torch.zeros(2, 3),
                   torch.tensor([[0.0, -1.0, 0.0]] * 2))
    K = intrinsics_matrix(70.0, 70.0, 39.5, 29.5).expand(2, 3, 3)
    return [t.to(device) for t in (means, quats, scales, opac, colours, cams, K)]


def test_backend_selection():
    assert select_backend("auto", torch.device("cpu")) == "fused"
    with pytest.raises(BackendError, match="CPU tensors"):
        select_backend("fused", torch.device("cuda"))
    with pytest.raises(BackendError, match="unknown rasterizer backend"):
        select_backend("opengl", torch.device("cpu"))
    if not gsplat_available():
        with pytest.raises(BackendError, match="gsplat"):
            select_backend("gsplat", torch.device("cpu"))


def test_bad_shapes_name_the_argument():
    means, quats, scales, opac, colours, cams, K = _scene(10)
    with pytest.raises(TypeCheckError):  # the annotations reject it too (the suite checks them at run time)
        rasterize(means, quats[:, :3], scales, opac, colours, cams, K, 80, 60)
    error = error_without_type_hooks("""
        import torch
        from pastel_core.gaussians.rasterize import rasterize
        from pastel_core.geometry.camera import intrinsics_matrix
        n = 10
        cams = torch.eye(4).expand(1, 4, 4).clone()
        cams[:, 2, 3] = 4.0
        rasterize(torch.zeros(n, 3), torch.ones(n, 3), torch.full((n, 3), 0.1), torch.full((n,), 0.5),
                  torch.rand(n, 3), cams, intrinsics_matrix(70.0, 70.0, 39.5, 29.5)[None], 80, 60)
    """)  # what a user gets
    assert error["type"] == "ShapeError" and "quats_wxyz" in error["message"], error
    with pytest.raises(ShapeError, match="quats_wxyz"):
        _check_shapes(means, quats[:, :3], scales, opac, colours, cams, K, None)
    with pytest.raises(ShapeError, match="colors"):
        _check_shapes(means, quats, scales, opac, colours[:5], cams, K, None)
    with pytest.raises(ShapeError, match="cam_from_world"):
        _check_shapes(means, quats, scales, opac, colours, cams, K[:1], None)


def test_sh_colours_render_like_their_precomputed_rgb():
    means, quats, scales, opac, coeffs, cams, K = _scene(200, sh_degree=2)
    out = rasterize(means, quats, scales, opac, coeffs, cams, K, 80, 60, sh_degree=2, backend="torch")
    rgb = sh_to_rgb(coeffs, means, camera_centers(cams), 2)
    ref = rasterize(means, quats, scales, opac, rgb, cams, K, 80, 60, backend="dense")
    torch.testing.assert_close(out.rgb, ref.rgb, atol=1e-5, rtol=1e-5)
    assert out.backend == "torch" and ref.backend == "dense"


@pytest.mark.gpu
@pytest.mark.skipif(not gsplat_available(), reason="needs CUDA and gsplat==1.5.3")
def test_gsplat_and_torch_backends_agree_on_the_gpu():  # pragma: no cover - no GPU in CI
    """Images to 1e-4 (gsplat's own test tolerance), gradients as gsplat's tests compare theirs."""
    results = {}
    for backend in ("gsplat", "torch"):
        params = [p.requires_grad_() if i < 5 else p for i, p in enumerate(_scene(5000, device="cuda"))]
        bg = torch.tensor([0.2, 0.3, 0.4], device="cuda")
        torch.cuda.synchronize()
        start = time.perf_counter()
        out = rasterize(*params, 160, 120, background=bg, backend=backend)
        (out.rgb.square().sum() + 0.01 * out.depth.sum() + out.alpha.sum()).backward()
        torch.cuda.synchronize()
        results[backend] = (out, [p.grad for p in params[:5]], time.perf_counter() - start)
    (a, grads_a, t_a), (b, grads_b, t_b) = results["gsplat"], results["torch"]
    print(f"gsplat {t_a * 1e3:.1f} ms, torch on CUDA {t_b * 1e3:.1f} ms (fwd + bwd, 5000 Gaussians, 160x120)")
    for x, y in ((a.rgb, b.rgb), (a.alpha, b.alpha)):
        torch.testing.assert_close(x, y, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(a.depth * a.alpha, b.depth * b.alpha, atol=1e-3, rtol=1e-3)
    for name, ga, gb in zip(("means", "quats", "scales", "opacities", "colors"), grads_a, grads_b, strict=True):
        cos = torch.nn.functional.cosine_similarity(ga.flatten(), gb.flatten(), dim=0)
        assert cos > 0.99, (name, float(cos))
        torch.testing.assert_close(ga, gb, atol=5e-3, rtol=0.2)
