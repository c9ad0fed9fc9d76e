"""``pastel bench raster``: forward + backward of ``rasterize`` on random scenes.

Per case: the ``torch`` backend (gsplat-1.5.3 projection, binning, the tiled
compositor and its analytic backward), the dense reference in the same run
where it fits, and peak memory in a fresh subprocess (VmHWM above the
imports). Where CUDA and gsplat are present, the same cases for ``gsplat``
and for the ``torch`` backend on the GPU.

Targets (2 CPU cores): >= 50x the dense reference at 2k Gaussians
and 128x96; >= 50 M Gaussian-pixel evaluations per second forward+backward
at 10k and 256x192; peak memory < 300 MB at 50k and 256x192. Evaluations
are the (Gaussian, 8x8 tile) pairs times 64 pixels: the work the tiles are
given (pixels that stopped early still count).

Machine limits, measured in the same run so the next step is clear:
``FLOP_PER_PAIR`` and ``BYTES_PER_PAIR`` count the compositor's arithmetic
and its tensor accesses per pair (forward and backward, read from
``composite.py``), against the measured sgemm rate and the rate of an
elementwise op on a cache-sized tensor (the compositor's chunks are sized to
stay in cache) and of a DRAM-sized one.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import torch

from pastel_core.gaussians.rasterize import rasterize
from pastel_core.gaussians.rasterize.gsplat_backend import gsplat_available
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.tiles import bin_tiles
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at

CASES = [(128, 96, 2000), (128, 96, 10000), (128, 96, 50000), (256, 192, 2000), (256, 192, 10000),
         (256, 192, 50000)]
TARGETS = {"speedup_vs_dense_min": 50.0, "evals_per_second_min": 50e6, "peak_mb_max": 300.0}
# Forward: E (6 MACs), clamp, exp2 (~10), threshold, 1 - alpha, cumprod, * T0, ratio, stop, weight, w f (5 MACs);
# backward: the weights again from the saved alpha, g . f (5 MACs), suffix sums, dL/dE, dQ (6 MACs), df (5 MACs).
FLOP_PER_PAIR = 84
# Tensor-sized reads + writes of 4 bytes: 22 in the forward, 28 in the backward.
BYTES_PER_PAIR = 50 * 4


def _scene(num: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    means = torch.randn(num, 3, generator=gen) * torch.tensor([1.0, 0.8, 0.5])
    quats = torch.randn(num, 4, generator=gen)
    log_scales = torch.log(torch.full((num, 3), 0.03)) + 0.3 * torch.randn(num, 3, generator=gen)
    return [means, quats, log_scales, torch.randn(num, generator=gen), torch.rand(num, 3, generator=gen)]


def _camera(width: int, height: int):
    cam = look_at(torch.tensor([[0.0, 0.0, -4.0]]), torch.zeros(1, 3), torch.tensor([[0.0, -1.0, 0.0]]))
    K = intrinsics_matrix(0.9 * width, 0.9 * width, (width - 1) / 2, (height - 1) / 2)[None]
    return cam.float(), K.float()


def _step(backend: str, num: int, width: int, height: int, device: str = "cpu") -> float:
    """Seconds for one forward + backward to every Gaussian parameter."""
    params = [p.to(device).requires_grad_() for p in _scene(num)]
    cam, K = (t.to(device) for t in _camera(width, height))
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)
    sync()
    start = time.perf_counter()
    means, quats, log_scales, logits, colours = params
    out = rasterize(means, quats, log_scales.exp(), torch.sigmoid(logits), colours, cam, K, width, height,
                    backend=backend)
    (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()
    sync()
    return time.perf_counter() - start


def _evaluations(num: int, width: int, height: int) -> int:
    means, quats, log_scales, logits, _ = _scene(num)
    cam, K = _camera(width, height)
    proj = project_gaussians(means, covariance(quats, log_scales.exp()), torch.sigmoid(logits), cam, K, width, height)
    return len(bin_tiles(proj, width, height, 8).gaussian) * 64


def _peak_mb(width: int, height: int, num: int) -> float:
    vmhwm = "print(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])\n"
    code = f"from bench.raster import _step\n_step('torch', {num}, {width}, {height})\n" + vmhwm
    base = "import torch\nfrom bench.raster import _step\n" + vmhwm
    root = Path(__file__).resolve().parents[1]
    run = lambda c: int(subprocess.run([sys.executable, "-c", c], capture_output=True, text=True, cwd=root,  # noqa: E731
                                       check=True).stdout.split()[-1])
    return (run(code) - run(base)) / 1024


def _best(fn, repeats: int) -> float:
    fn()  # warm-up
    return min(fn() for _ in range(repeats))


def machine_limits() -> dict:
    """Measured sgemm FLOP/s, and element rates of an elementwise multiply in cache and from DRAM."""
    a = torch.rand(1024, 1024)

    def timed(fn, n):
        fn()
        start = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - start) / n

    gemm = 2 * 1024**3 / timed(lambda: a @ a, 10)
    small, large = torch.rand(128 * 64 * 64), torch.rand(64 * 2**20)
    cached = small.numel() / timed(lambda: small * small, 200)
    dram = large.numel() / timed(lambda: large * large, 5)
    # An elementwise multiply makes 3 accesses per element.
    return {"sgemm_flop_per_second": gemm, "cached_bytes_per_second": cached * 12, "dram_bytes_per_second": dram * 12}


def bench_raster(cases=CASES, repeats: int = 3, peak_memory: bool = True) -> dict:
    limits = machine_limits()
    rows = []
    for width, height, num in cases:
        seconds = _best(lambda w=width, h=height, n=num: _step("torch", n, w, h), repeats)
        evals = _evaluations(num, width, height)
        row = {"width": width, "height": height, "gaussians": num, "torch_seconds": seconds, "evals": evals,
               "evals_per_second": evals / seconds}
        row["fraction_of_flop_bound"] = evals * FLOP_PER_PAIR / seconds / limits["sgemm_flop_per_second"]
        row["fraction_of_cached_traffic_bound"] = evals * BYTES_PER_PAIR / seconds / limits["cached_bytes_per_second"]
        if num <= 2000 and width * height <= 128 * 96:
            row["dense_seconds"] = _step("dense", num, width, height)
            row["speedup_vs_dense"] = row["dense_seconds"] / seconds
        if peak_memory:
            row["peak_mb_above_import"] = _peak_mb(width, height, num)
        if gsplat_available():  # pragma: no cover - needs a GPU
            row["gsplat_cuda_seconds"] = _best(lambda w=width, h=height, n=num: _step("gsplat", n, w, h, "cuda"),
                                               repeats)
            row["torch_cuda_seconds"] = _best(lambda w=width, h=height, n=num: _step("torch", n, w, h, "cuda"),
                                              repeats)
        rows.append(row)
    by_case = {(r["width"], r["height"], r["gaussians"]): r for r in rows}
    met = {}
    if (128, 96, 2000) in by_case and "speedup_vs_dense" in by_case[(128, 96, 2000)]:
        met["speedup_vs_dense"] = by_case[(128, 96, 2000)]["speedup_vs_dense"] >= TARGETS["speedup_vs_dense_min"]
    if (256, 192, 10000) in by_case:
        met["evals_per_second"] = by_case[(256, 192, 10000)]["evals_per_second"] >= TARGETS["evals_per_second_min"]
    if (256, 192, 50000) in by_case and peak_memory:
        met["peak_mb"] = by_case[(256, 192, 50000)]["peak_mb_above_import"] < TARGETS["peak_mb_max"]
    return {"benchmark": "raster", "backend": "torch (tiles 8x8, analytic backward)", "rows": rows,
            "targets": TARGETS, "targets_met": met, "machine": {"torch_threads": torch.get_num_threads(), **limits,
                                                                "flop_per_pair": FLOP_PER_PAIR,
                                                                "bytes_per_pair": BYTES_PER_PAIR},
            "gpu": torch.cuda.get_device_name() if torch.cuda.is_available() else None}


if __name__ == "__main__":
    print(json.dumps(bench_raster(), indent=2))
