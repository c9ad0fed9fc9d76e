"""``pastel bench raster``: forward + backward of ``rasterize`` on random scenes.

Per case, side by side in one run: the ``fused`` backend (the CPU default:
projection and binning in torch, the fused Numba compositor) and the
``torch`` backend (the same projection, the compositor of torch ops), the
forward and backward of the fused one apart, the dense reference where it
fits, and the fused backend's peak memory in a fresh subprocess (VmHWM above
the imports). Where CUDA and gsplat are present, the same cases for
``gsplat`` and for the ``torch`` backend on the GPU.

Targets (2 CPU cores): >= 50x the dense reference at 2k Gaussians and
128x96; >= 15% of the same run's sgemm FLOP bound at 10k and 256x192
(``fraction_of_flop_bound``: evaluations/s x ``FLOP_PER_PAIR`` / sgemm
FLOP/s); peak memory < 300 MB at 50k and 256x192. Evaluations are the
(Gaussian, 8x8 tile) pairs times 64 pixels: the work the tiles are given
(pixels that stopped early still count, and so do the pairs the fused
binning culls because they composite nothing: the count is the same for
every design).

``FLOP_PER_PAIR`` (84) and ``BYTES_PER_PAIR`` count the arithmetic and the
tensor accesses per evaluation of the torch-ops compositor (forward and
backward, read from ``composite.py``); they stay fixed whatever a design
needs, so that the fractions compare designs. The machine's sgemm rate and
the rates of an elementwise op on a cache-sized and a DRAM-sized tensor are
measured in the same run, before and after the cases; the fractions use the
best of them.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numba
import torch

from pastel_core.gaussians.rasterize import rasterize
from pastel_core.gaussians.rasterize.gsplat_backend import gsplat_available
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.tiles import bin_tiles
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at

CASES = [(128, 96, 2000), (256, 192, 10000), (256, 192, 50000), (480, 360, 50000), (480, 360, 150000)]
TARGETS = {"speedup_vs_dense_min": 50.0, "fraction_of_flop_bound_min": 0.15, "peak_mb_max": 300.0}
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


def _phases(backend: str, num: int, width: int, height: int, device: str = "cpu") -> tuple[float, float]:
    """Seconds of one forward and of its backward to every Gaussian parameter."""
    params = [p.to(device).requires_grad_() for p in _scene(num)]
    cam, K = (t.to(device) for t in _camera(width, height))
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)
    sync()
    start = time.perf_counter()
    means, quats, log_scales, logits, colours = params
    out = rasterize(means, quats, log_scales.exp(), torch.sigmoid(logits), colours, cam, K, width, height,
                    backend=backend)
    loss = out.rgb.sum() + out.depth.sum() + out.alpha.sum()
    sync()
    forward = time.perf_counter()
    loss.backward()
    sync()
    return forward - start, time.perf_counter() - forward


def _step(backend: str, num: int, width: int, height: int, device: str = "cpu") -> float:
    """Seconds for one forward + backward to every Gaussian parameter."""
    return sum(_phases(backend, num, width, height, device))


def _evaluations(num: int, width: int, height: int) -> int:
    means, quats, log_scales, logits, _ = _scene(num)
    cam, K = _camera(width, height)
    proj = project_gaussians(means, covariance(quats, log_scales.exp()), torch.sigmoid(logits), cam, K, width, height)
    return len(bin_tiles(proj, width, height, 8).gaussian) * 64


def _peak_mb(width: int, height: int, num: int) -> float:
    vmhwm = "print(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])\n"
    code = f"from bench.raster import _step\n_step('fused', {num}, {width}, {height})\n" + vmhwm
    base = "import torch\nfrom bench.raster import _step\n_step('fused', 10, 16, 16)\n" + vmhwm  # kernels loaded
    root = Path(__file__).resolve().parents[1]
    run = lambda c: int(subprocess.run([sys.executable, "-c", c], capture_output=True, text=True, cwd=root,  # noqa: E731
                                       check=True).stdout.split()[-1])
    return (run(code) - run(base)) / 1024


def _best(fn, repeats: int) -> float:
    fn()  # warm-up
    return min(fn() for _ in range(repeats))


def machine_limits(rounds: int = 3) -> dict:
    """Measured sgemm FLOP/s (the best of ``rounds`` timings of 10 products: on a shared machine a single one
    moved from 200 to 300 GFLOP/s within minutes, and the bound is what the machine can do), and element rates
    of an elementwise multiply in cache and from DRAM."""
    a = torch.rand(1024, 1024)

    def timed(fn, n):
        fn()
        start = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - start) / n

    gemm = max(2 * 1024**3 / timed(lambda: a @ a, 10) for _ in range(rounds))
    small, large = torch.rand(128 * 64 * 64), torch.rand(64 * 2**20)
    cached = small.numel() / timed(lambda: small * small, 200)
    dram = large.numel() / timed(lambda: large * large, 5)
    # An elementwise multiply makes 3 accesses per element.
    return {"sgemm_flop_per_second": gemm, "cached_bytes_per_second": cached * 12, "dram_bytes_per_second": dram * 12}


def _case(width: int, height: int, num: int, repeats: int, peak_memory: bool) -> dict:
    evals = _evaluations(num, width, height)
    fused_fwd, fused_bwd = min((_phases("fused", num, width, height) for _ in range(repeats + 1)), key=sum)
    seconds = fused_fwd + fused_bwd
    torch_seconds = _best(lambda: _step("torch", num, width, height), repeats)
    row = {"width": width, "height": height, "gaussians": num, "evals": evals, "fused_seconds": seconds,
           "fused_forward_seconds": fused_fwd, "fused_backward_seconds": fused_bwd, "torch_seconds": torch_seconds,
           "speedup_vs_torch_compositor": torch_seconds / seconds, "evals_per_second": evals / seconds,
           "torch_evals_per_second": evals / torch_seconds}
    if num <= 2000 and width * height <= 128 * 96:
        row["dense_seconds"] = _step("dense", num, width, height)
        row["speedup_vs_dense"] = row["dense_seconds"] / seconds
    if peak_memory:
        row["peak_mb_above_import"] = _peak_mb(width, height, num)
    if gsplat_available():  # pragma: no cover - needs a GPU
        row["gsplat_cuda_seconds"] = _best(lambda: _step("gsplat", num, width, height, "cuda"), repeats)
        row["torch_cuda_seconds"] = _best(lambda: _step("torch", num, width, height, "cuda"), repeats)
    return row


def bench_raster(cases=CASES, repeats: int = 3, peak_memory: bool = True) -> dict:
    _step("fused", 10, 16, 16)  # compiles (or loads) the kernels outside the timings
    before = machine_limits()
    rows = [_case(width, height, num, repeats, peak_memory) for width, height, num in cases]
    after = machine_limits()
    limits = {key: max(before[key], after[key]) for key in before}  # the bound: the best the machine showed
    for row in rows:
        work = row["evals"] * FLOP_PER_PAIR
        row["fraction_of_flop_bound"] = work / row["fused_seconds"] / limits["sgemm_flop_per_second"]
        row["torch_fraction_of_flop_bound"] = work / row["torch_seconds"] / limits["sgemm_flop_per_second"]
        row["fraction_of_cached_traffic_bound"] = (row["evals"] * BYTES_PER_PAIR / row["fused_seconds"]
                                                   / limits["cached_bytes_per_second"])
    by_case = {(r["width"], r["height"], r["gaussians"]): r for r in rows}
    met = {}
    if (128, 96, 2000) in by_case and "speedup_vs_dense" in by_case[(128, 96, 2000)]:
        met["speedup_vs_dense"] = by_case[(128, 96, 2000)]["speedup_vs_dense"] >= TARGETS["speedup_vs_dense_min"]
    if (256, 192, 10000) in by_case:
        met["fraction_of_flop_bound"] = (by_case[(256, 192, 10000)]["fraction_of_flop_bound"]
                                         >= TARGETS["fraction_of_flop_bound_min"])
    if (256, 192, 50000) in by_case and peak_memory:
        met["peak_mb"] = by_case[(256, 192, 50000)]["peak_mb_above_import"] < TARGETS["peak_mb_max"]
    return {"benchmark": "raster", "backend": "fused (Numba compositor) beside torch (compositor of torch ops); "
                                              "8x8 tiles, analytic backwards",
            "rows": rows, "targets": TARGETS, "targets_met": met,
            "machine": {"torch_threads": torch.get_num_threads(), "numba_threads": numba.get_num_threads(), **limits,
                        "sgemm_before": before["sgemm_flop_per_second"], "sgemm_after": after["sgemm_flop_per_second"],
                        "flop_per_pair": FLOP_PER_PAIR, "bytes_per_pair": BYTES_PER_PAIR},
            "gpu": torch.cuda.get_device_name() if torch.cuda.is_available() else None}


if __name__ == "__main__":
    print(json.dumps(bench_raster(), indent=2))
