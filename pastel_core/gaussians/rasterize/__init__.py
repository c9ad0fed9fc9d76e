"""Differentiable Gaussian rasterization (docs/rasterizer.md).

``render.rasterize`` is the entry point; ``project`` holds gsplat 1.5.3's
projection (the reference), ``fused_project`` the same projection in Numba,
``fused`` and ``fused_autograd`` the fused Numba compositor of the ``fused``
backend (the CPU default), ``tiles`` and ``composite`` the
binning and the compositor of torch ops of the ``torch`` backend (analytic
backward), ``reference`` the dense test reference, ``sh`` the spherical
harmonics and ``gsplat_backend`` the CUDA backend.
"""

from pastel_core.gaussians.rasterize.render import BACKENDS, Rasterized, rasterize, select_backend

__all__ = ["BACKENDS", "Rasterized", "rasterize", "select_backend"]
