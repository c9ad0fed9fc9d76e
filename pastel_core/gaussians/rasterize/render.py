"""``rasterize``: the one entry point that renders 3D Gaussians, whatever the backend.

Backends (``backend=``):

* ``"fused"``: CPU: the gsplat-1.5.3 projection fused in Numba
  (``fused_project``; the torch one, ``project``, when the intrinsics need a
  gradient), the binning, and the fused Numba compositor (``fused``),
  forward and backward.
* ``"torch"``: pure PyTorch, CPU or CUDA: the same projection, and the tiled
  compositor of torch ops with its analytic backward (``composite``); the
  reference the fused one is measured against, and the CUDA path without
  gsplat.
* ``"gsplat"``: gsplat 1.5.3 on CUDA (``gsplat_backend``).
* ``"dense"``: the dense reference (``reference``): every pixel against every
  Gaussian, autograd; tiny scenes only (tests).
* ``"auto"`` (default): gsplat when the tensors are on CUDA and gsplat
  imports, torch on CUDA without it, fused on CPU.

Inputs follow gsplat's conventions where pastel's do not decide otherwise:
post-activation scales and opacities, quaternions (w, x, y, z), colours
either D channels ``[N, D]`` (or per camera ``[C, N, D]``; RGB, or RGB plus
extra features such as a dynamic flag) or, with ``sh_degree``, SH
coefficients ``[N, K, 3]``; cameras are ``cam_from_world`` (OpenCV axes)
with intrinsics ``K`` in pastel's pixels (centres at integer coordinates).
Gradients reach every Gaussian parameter and ``cam_from_world``.
"""

from dataclasses import dataclass

import torch
from jaxtyping import Float, Int
from torch import Tensor

from pastel_core.errors import BackendError, ShapeError
from pastel_core.gaussians.rasterize.composite import composite_tiles
from pastel_core.gaussians.rasterize.fused_project import project_fused
from pastel_core.gaussians.rasterize.gsplat_backend import gsplat_available, rasterize_gsplat
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.reference import composite_dense
from pastel_core.gaussians.rasterize.sh import sh_to_rgb
from pastel_core.geometry.se3 import camera_centers

BACKENDS = ("auto", "fused", "torch", "gsplat", "dense")


@dataclass(frozen=True)
class Rasterized:
    rgb: Float[Tensor, "C H W D"]  # the composited colour channels (RGB, plus any extra ones given)
    depth: Float[Tensor, "C H W"]  # expected camera z (sum w z / alpha); 0 where alpha is 0
    alpha: Float[Tensor, "C H W"]
    # The screen-space means the compositor used (call .retain_grad() before backward for densification);
    # the gsplat backend's are in gsplat's pixels (pastel's + 0.5), which leaves their gradients unchanged.
    means2d: Float[Tensor, "C N 2"]
    radii: Int[Tensor, "C N 2"]  # per-axis extent in pixels, 0 = culled
    backend: str


def select_backend(backend: str, device: torch.device) -> str:
    if backend not in BACKENDS:
        raise BackendError(f"unknown rasterizer backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if backend == "auto":
        if device.type == "cuda":
            return "gsplat" if gsplat_available() else "torch"
        return "fused" if device.type == "cpu" else "torch"
    if backend == "gsplat" and not gsplat_available():
        raise BackendError("rasterizer backend 'gsplat' needs a CUDA device and gsplat==1.5.3 "
                           "(pip install -e '.[gpu]'); use 'torch' or 'auto'")
    if backend == "fused" and device.type != "cpu":
        raise BackendError(f"rasterizer backend 'fused' runs on CPU tensors, got {device}; use 'torch' or 'auto'")
    return backend


def _check_shapes(means, quats, scales, opacities, colors, cam_from_world, K, sh_degree) -> None:
    n = means.shape[0]
    expected = {"means": (means, (n, 3)), "quats_wxyz": (quats, (n, 4)), "scales": (scales, (n, 3)),
                "opacities": (opacities, (n,))}
    for name, (x, shape) in expected.items():
        if tuple(x.shape) != shape:
            raise ShapeError(f"rasterize: {name}", tuple(x.shape), str(list(shape)))
    c = cam_from_world.shape[0]
    if cam_from_world.shape != (c, 4, 4) or K.shape != (c, 3, 3):
        raise ShapeError("rasterize: cam_from_world and K", (tuple(cam_from_world.shape), tuple(K.shape)),
                         "[C, 4, 4] and [C, 3, 3]")
    if sh_degree is not None:
        ok = colors.dim() == 3 and colors.shape[0] == n and colors.shape[2] == 3
    else:
        ok = (colors.dim() == 2 and colors.shape[0] == n) or (colors.dim() == 3 and colors.shape[:2] == (c, n))
    if not ok:
        want = "[N, K, 3] SH coefficients" if sh_degree is not None else "[N, D] or [C, N, D] colours"
        raise ShapeError("rasterize: colors", tuple(colors.shape), want)


def rasterize(
    means: Float[Tensor, "N 3"], quats_wxyz: Float[Tensor, "N 4"], scales: Float[Tensor, "N 3"],
    opacities: Float[Tensor, " N"], colors: Tensor, cam_from_world: Float[Tensor, "C 4 4"],
    K: Float[Tensor, "C 3 3"], width: int, height: int, *, near: float = 0.01, far: float = 1e10,
    background: Float[Tensor, "*C D"] | None = None, sh_degree: int | None = None, backend: str = "auto",
    tile: int = 8, chunk: int = 64,
) -> Rasterized:
    _check_shapes(means, quats_wxyz, scales, opacities, colors, cam_from_world, K, sh_degree)
    chosen = select_backend(backend, means.device)
    cam_from_world, K = cam_from_world.to(means), K.to(means)  # one dtype and device (cameras stay differentiable)
    if chosen == "gsplat":
        rgb, depth, alpha, meta = rasterize_gsplat(means, quats_wxyz, scales, opacities, colors, cam_from_world, K,
                                                   width, height, near, far, background, sh_degree)
        return Rasterized(rgb, depth, alpha, meta["means2d"], meta["radii"], chosen)
    if chosen == "fused" and not K.requires_grad:
        proj = project_fused(means, quats_wxyz, scales, opacities, cam_from_world, K, width, height, near, far)
    else:
        proj = project_gaussians(means, covariance(quats_wxyz, scales), opacities, cam_from_world, K, width,
                                 height, near, far)
    if sh_degree is not None:
        colors = sh_to_rgb(colors, means, camera_centers(cam_from_world), sh_degree)
    bg = None if background is None else background.reshape(-1, 1, 1, colors.shape[-1])  # [1 or C, 1, 1, D]
    if chosen == "dense":
        out = composite_dense(proj, opacities, colors, width, height, None)
    else:
        out = composite_tiles(proj, opacities, colors, width, height, None, tile=tile, chunk=chunk,
                              fused_kernels=chosen == "fused")
    rgb = out.rgb if bg is None else out.rgb + (1.0 - out.alpha)[..., None] * bg
    return Rasterized(rgb, out.depth, out.alpha, proj.means2d, proj.radii, chosen)
