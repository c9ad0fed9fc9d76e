"""The tiled compositor against the dense reference: images, depth, alpha and
gradients, on random scenes with opaque layers (stops), several cameras,
image sizes that are not multiples of the tile, and small chunks."""

import pytest
import torch

from pastel_core.gaussians.rasterize.composite import composite_tiles
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.reference import composite_dense
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at

F64 = torch.float64


def _scene(n=120, seed=0, opacity_scale=4.0):
    gen = torch.Generator().manual_seed(seed)
    means = torch.randn(n, 3, generator=gen, dtype=F64) * torch.tensor([0.8, 0.6, 0.5], dtype=F64)
    quats = torch.randn(n, 4, generator=gen, dtype=F64)
    log_scales = torch.log(torch.full((n, 3), 0.08, dtype=F64)) + 0.5 * torch.randn(n, 3, generator=gen, dtype=F64)
    logits = torch.randn(n, generator=gen, dtype=F64) * opacity_scale  # many near-opaque ones: stops
    colours = torch.rand(n, 3, generator=gen, dtype=F64)
    return means, quats, log_scales, logits, colours


def _cameras():
    eyes = torch.tensor([[0.0, 0.0, -4.0], [1.5, -0.5, -3.5]], dtype=F64)
    return look_at(eyes, torch.zeros(2, 3, dtype=F64), torch.tensor([[0.0, -1.0, 0.0]] * 2, dtype=F64))


def _render(params, compositor, width=29, height=21, **kw):
    means, quats, log_scales, logits, colours = params
    opac = torch.sigmoid(logits)
    K = intrinsics_matrix(30.0, 30.0, (width - 1) / 2, (height - 1) / 2).to(F64).expand(2, 3, 3)
    proj = project_gaussians(means, covariance(quats, torch.exp(log_scales)), opac, _cameras(), K, width, height)
    return compositor(proj, opac, colours, width, height, torch.tensor([0.1, 0.2, 0.3], dtype=F64), **kw)


@pytest.mark.parametrize(("tile", "chunk"), [(8, 64), (16, 5), (4, 1)])
def test_tiles_equal_the_dense_reference(tile, chunk):
    params = _scene()
    dense = _render(params, composite_dense)
    tiled = _render(params, composite_tiles, tile=tile, chunk=chunk)
    assert float(dense.alpha.max()) > 0.99  # opaque enough for early stops
    for a, b in ((dense.rgb, tiled.rgb), (dense.depth, tiled.depth), (dense.alpha, tiled.alpha)):
        torch.testing.assert_close(b, a, rtol=1e-10, atol=1e-10)


def test_tile_gradients_equal_the_dense_reference():
    params = [p.requires_grad_() for p in _scene(n=60, seed=1)]
    grads = []
    for compositor, kw in ((composite_dense, {}), (composite_tiles, {"chunk": 7})):
        for p in params:
            p.grad = None
        out = _render(params, compositor, **kw)
        (out.rgb.square().sum() + 0.1 * out.depth.sum() + out.alpha.sum()).backward()
        grads.append([p.grad.clone() for p in params])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-8, atol=1e-10)
