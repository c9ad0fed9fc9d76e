"""Compile pastel's Numba kernels into the test session's cache before the tests, in two processes at once
(``make test`` passes ``--compile-kernels-first``; docs/testing.md).

Numba compiles on one core, so a cold cache otherwise costs the tier the sum of every kernel's compilation,
paid inside whichever test first renders, fits or builds a panorama. Two processes, each compiling its own
kernels (no two write the same kernel's cache index), take the longer of the two on a 2-core machine. A
kernel or a specialisation they miss is compiled by the first test that needs it, as without them.

``python -m tests.helpers.kernels GROUP`` runs one group with the cache in ``NUMBA_CACHE_DIR``.
"""

import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _rasterizer() -> None:
    """The fused projection, binning, compositing and scatter, forward and backward, in float32 (the fit) and
    float64 (the exactness tests). The compositor's backward compiles once per number of colour channels: 3
    (renders), 4 (the fit's colour and dynamic flag) and 1 (the refinement's guard)."""
    import torch

    from pastel_core.gaussians.rasterize import rasterize
    from pastel_core.geometry.camera import intrinsics_matrix

    for dtype, channels in ((torch.float32, 3), (torch.float32, 4), (torch.float32, 1), (torch.float64, 3)):
        gen = torch.Generator().manual_seed(0)
        means = (torch.randn(60, 3, generator=gen, dtype=dtype) * 0.5).requires_grad_()
        quats = torch.randn(60, 4, generator=gen, dtype=dtype).requires_grad_()
        scales = torch.full((60, 3), 0.1, dtype=dtype).requires_grad_()
        opacities = torch.full((60,), 0.7, dtype=dtype).requires_grad_()
        colours = torch.rand(60, channels, generator=gen, dtype=dtype).requires_grad_()
        cam = torch.eye(4, dtype=dtype).repeat(2, 1, 1)
        cam[:, 2, 3] = torch.tensor([3.0, 3.5], dtype=dtype)
        K = intrinsics_matrix(30.0, 30.0, 15.5, 11.5).to(dtype).expand(2, 3, 3)
        out = rasterize(means, quats, scales, opacities, colours, cam.requires_grad_(), K, 32, 24,
                        background=torch.ones(channels, dtype=dtype), backend="fused")
        (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()


def _ssim_and_panorama() -> None:
    """The fit's SSIM forward and backward in float32 and float64, and the panorama build of the tiny scene."""
    import torch

    from pastel_core.fileio.store import ArtifactStore, StoreSpec
    from pastel_core.fit.ssim import ssim_mean
    from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
    from pastel_core.scenes.source import describe_scene
    from pastel_core.scenes.stage import IngestConfig, ingest_stage
    from pastel_core.synth.generate import generate_scene

    for dtype in (torch.float32, torch.float64):
        x = torch.linspace(0, 1, 24 * 32 * 3, dtype=dtype).reshape(24, 32, 3).requires_grad_()
        ssim_mean(x, torch.rand(24, 32, 3, dtype=dtype)).backward()
    with tempfile.TemporaryDirectory(prefix="pastel-kernels-") as tmp:
        generate_scene(Path(tmp) / "tiny", "tiny", seed=0)
        store = ArtifactStore(StoreSpec(root=Path(tmp) / "store"))
        scene = ingest_stage(describe_scene(Path(tmp) / "tiny"), IngestConfig(), store)
        panorama_stage(scene, PanoramaConfig(width_px=128, height_px=64), store)


GROUPS = {"rasterizer": _rasterizer, "ssim-panorama": _ssim_and_panorama}


def compile_kernels_first(cache: Path) -> float | None:
    """Every group in its own process, into ``cache``; the seconds it took, or None when ``cache`` already
    holds compiled kernels (a test session's cache is kept while the source is unchanged)."""
    if any(cache.rglob("*.nbi")):
        return None
    start = time.perf_counter()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    runs = [subprocess.Popen([sys.executable, "-m", "tests.helpers.kernels", group], cwd=ROOT, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for group in GROUPS]
    for group, run in zip(GROUPS, runs, strict=True):
        output, _ = run.communicate()
        if run.returncode != 0:  # the tests that use these kernels compile them, and fail where they are broken
            warnings.warn(f"compiling the {group} kernels first failed ({run.returncode}):\n{output[-2000:]}",
                          stacklevel=1)
    return time.perf_counter() - start


if __name__ == "__main__":
    GROUPS[sys.argv[1]]()
