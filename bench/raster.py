"""``pastel bench raster``: forward + backward of the ``torch`` tiled
compositor (with the gsplat-1.5.3 projection) on random scenes, against the
dense reference in the same run where the reference fits, with peak memory
measured in a fresh subprocess per case (VmHWM).

Targets (issue 5, 2 CPU cores): >= 50x the dense reference at 2k Gaussians
and 128x96; >= 50 M Gaussian-pixel evaluations per second forward+backward
at 10k and 256x192; peak memory < 300 MB at 50k and 256x192. Evaluations are
(Gaussian, tile) pairs x pixels per tile: the work the tiles actually do.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import torch

from pastel_core.gaussians.rasterize.composite import composite_tiles
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.reference import composite_dense
from pastel_core.gaussians.rasterize.tiles import bin_tiles
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at

CASES = [(128, 96, 2000), (128, 96, 10000), (128, 96, 50000), (256, 192, 2000), (256, 192, 10000),
         (256, 192, 50000)]
TARGETS = {"speedup_vs_dense_min": 50.0, "evals_per_second_min": 50e6, "peak_mb_max": 300.0}


def _scene(num: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    means = torch.randn(num, 3, generator=gen) * torch.tensor([1.0, 0.8, 0.5])
    quats = torch.randn(num, 4, generator=gen)
    log_scales = torch.log(torch.full((num, 3), 0.03)) + 0.3 * torch.randn(num, 3, generator=gen)
    return [means, quats, log_scales, torch.randn(num, generator=gen), torch.rand(num, 3, generator=gen)]


def _step(compositor, num: int, width: int, height: int):
    params = [p.requires_grad_() for p in _scene(num)]
    cam = look_at(torch.tensor([[0.0, 0.0, -4.0]]), torch.zeros(1, 3), torch.tensor([[0.0, -1.0, 0.0]]))
    K = intrinsics_matrix(0.9 * width, 0.9 * width, (width - 1) / 2, (height - 1) / 2)[None]
    start = time.perf_counter()
    opac = torch.sigmoid(params[3])
    proj = project_gaussians(params[0], covariance(params[1], params[2].exp()), opac, cam.float(), K.float(),
                             width, height)
    out = compositor(proj, opac, params[4], width, height)
    (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()
    seconds = time.perf_counter() - start
    pairs = len(bin_tiles(proj, width, height, 8).gaussian)
    return seconds, pairs * 64


def _peak_mb(width: int, height: int, num: int) -> float:
    code = ("from bench.raster import _step\nfrom pastel_core.gaussians.rasterize.composite import composite_tiles\n"
            f"_step(composite_tiles, {num}, {width}, {height})\n"
            "print(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])\n"
            "import torch\n")
    base = ("import torch\nfrom bench.raster import _step\n"
            "print(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])\n")
    root = Path(__file__).resolve().parents[1]
    run = lambda c: int(subprocess.run([sys.executable, "-c", c], capture_output=True, text=True, cwd=root,  # noqa: E731
                                       check=True).stdout.split()[-1])
    return (run(code) - run(base)) / 1024


def bench_raster(cases=CASES, repeats: int = 3, peak_memory: bool = True) -> dict:
    rows = []
    for width, height, num in cases:
        times, evals = [], 0
        for _ in range(repeats):
            seconds, evals = _step(composite_tiles, num, width, height)
            times.append(seconds)
        row = {"width": width, "height": height, "gaussians": num, "tiles_seconds": min(times),
               "evals": evals, "evals_per_second": evals / min(times)}
        if num <= 2000 and width * height <= 128 * 96:
            row["dense_seconds"] = _step(composite_dense, num, width, height)[0]
            row["speedup_vs_dense"] = row["dense_seconds"] / row["tiles_seconds"]
        if peak_memory:
            row["peak_mb_above_import"] = _peak_mb(width, height, num)
        rows.append(row)
    return {"benchmark": "raster", "backend": "torch (tiles, autograd backward)", "rows": rows, "targets": TARGETS,
            "machine": {"torch_threads": torch.get_num_threads()}}


if __name__ == "__main__":
    print(json.dumps(bench_raster(), indent=2))
