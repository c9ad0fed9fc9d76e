"""``pastel bench panorama``: the panorama build on the ``bench`` scene
(200 frames of 360x480 at 1x, about 35 M points, 2048x2048 panorama) against
its irreducible kernels on the same points, measured side by side.

Kernels: one ``torch.atan2`` over all points and one ``scatter_reduce`` (amin)
of their distances into a 2048x2048 float32 buffer, contiguous float32.
Targets: build / kernels <= 3, peak memory < 4 GiB, planning < 1 s.
Peak memory is the build's high-water mark of resident memory, measured in a
fresh subprocess from /proc/self/status VmHWM (``ru_maxrss`` would inherit
the forking parent's size); it includes the memory-mapped frames the build touches.
"""

import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from bench.scenes import bench_scene
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.geometry.camera import backproject_depth
from pastel_core.geometry.equirect import angles_from_points, pixel_index, uv_from_angles
from pastel_core.geometry.se3 import se3_inverse, transform_points
from pastel_core.panorama.build import PanoramaInputs, build_panorama
from pastel_core.panorama.stage import PanoramaConfig, split_hulls
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.trajectory.config import SourceSchedule
from pastel_core.trajectory.plan import PanoramaGeometry, plan_panorama

TARGETS = {"ratio_max": 3.0, "peak_memory_gib_max": 4.0, "planning_seconds_max": 1.0}


def _ingest(scene: Path, store_root: Path) -> SceneArtifact:
    store = ArtifactStore(StoreSpec(root=store_root))
    return ingest_stage(describe_scene(scene), IngestConfig(factor=1, splits=("train",)), store)


def _inputs(art: SceneArtifact, store_root: Path) -> PanoramaInputs:
    store = ArtifactStore(StoreSpec(root=store_root))
    train = art.splits["train"]
    return PanoramaInputs(store.get_array(train.depth_m, mmap=True), store.get_array(train.rgb, mmap=True),
                          torch.from_numpy(store.get_array(train.cam_from_world)),
                          torch.from_numpy(store.get_array(train.intrinsics)),
                          torch.tensor(art.world_up, dtype=torch.float64))


def _kernel_operands(inputs: PanoramaInputs, pano_from_world: torch.Tensor, width: int, height: int):
    """x, y, distance and pixel index of every valid point, contiguous."""
    xs, ys, ds, idx = [], [], [], []
    world_from_cam = se3_inverse(inputs.cam_from_world)
    for t in range(len(inputs.depth_m)):
        depth = torch.from_numpy(np.array(inputs.depth_m[t]))
        pts = backproject_depth(depth.double(), inputs.intrinsics[t], world_from_cam[t]).reshape(-1, 3)
        pts = transform_points(pano_from_world, pts[depth.reshape(-1) > 0]).float()
        theta, phi, dist = angles_from_points(pts)
        u, v = uv_from_angles(theta, phi, width, height)
        xs.append(pts[:, 0])
        ys.append(pts[:, 1])
        ds.append(dist)
        idx.append(pixel_index(u, v, width, height))
    return torch.cat(xs), torch.cat(ys), torch.cat(ds), torch.cat(idx)


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def _peak_memory(art: SceneArtifact, store_root: Path, cfg: PanoramaConfig) -> dict:
    manifest = store_root / "scene.json"
    manifest.write_text(art.model_dump_json())
    code = (
        "import json, math, resource, sys\n"
        "from pathlib import Path\n"
        "from bench.panorama import _inputs\n"
        "from pastel_core.artifacts.models import SceneArtifact\n"
        "from pastel_core.panorama.build import build_panorama\n"
        f"art = SceneArtifact.model_validate_json(Path({str(manifest)!r}).read_text())\n"
        f"inp = _inputs(art, Path({str(store_root)!r}))\n"
        "hwm = lambda: int(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])\n"
        "before = hwm()\n"
        f"build_panorama(inp, {cfg.width_px}, {cfg.height_px}, {cfg.near_fraction}, "
        f"math.radians({cfg.alpha_deg}), {cfg.chunk_points}, {cfg.median_stride})\n"
        "after = hwm()\n"
        "print(json.dumps({'before_kib': before, 'after_kib': after}))\n"
    )
    root = Path(__file__).resolve().parents[1]
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, check=True)
    rss = json.loads(result.stdout.strip().splitlines()[-1])
    return {"peak_rss_gib": rss["after_kib"] / 2**20, "rss_before_build_gib": rss["before_kib"] / 2**20}


def bench_panorama(scene: Path | None = None, repeats: int = 7) -> dict:
    cfg = PanoramaConfig()
    with tempfile.TemporaryDirectory(prefix="pastel-bench-panorama-") as tmp:
        tmp = Path(tmp)
        scene = bench_scene(scene, tmp)
        art = _ingest(scene, tmp / "store")
        inputs = _inputs(art, tmp / "store")
        args = (cfg.width_px, cfg.height_px, cfg.near_fraction, math.radians(cfg.alpha_deg), cfg.chunk_points,
                cfg.median_stride)
        built = build_panorama(inputs, *args)  # warm-up: page cache, allocator
        x, y, dist, idx = _kernel_operands(inputs, built.pano_from_world, cfg.width_px, cfg.height_px)
        buffer = torch.empty(cfg.width_px * cfg.height_px, dtype=torch.float32)

        def kernels():
            torch.atan2(y, x)
            buffer.fill_(math.inf).scatter_reduce_(0, idx, dist, "amin")

        build_times, kernel_times = [], []
        for _ in range(repeats):  # interleaved, so load changes hit both
            build_times += _time(lambda: build_panorama(inputs, *args), 1)
            kernel_times += _time(kernels, 1)
        geo = PanoramaGeometry(built.centre_in_world, built.pano_from_world, built.world_up, cfg.width_px,
                               cfg.height_px, math.radians(cfg.alpha_deg), built.median_distance_m,
                               split_hulls(built.hull_uv, built.hull_offsets))
        planning = _time(lambda: plan_panorama(inputs.cam_from_world, geo, 8, 49, SourceSchedule.VIDEO), repeats)
        memory = _peak_memory(art, tmp / "store", cfg)
    build_s, kernel_s = min(build_times), min(kernel_times)
    points = int(x.numel())
    return {
        "benchmark": "panorama", "points": points, "panorama": [cfg.height_px, cfg.width_px],
        "build_seconds": build_s, "kernel_seconds": kernel_s, "ratio": build_s / kernel_s,
        "points_per_second": points / build_s, "build_seconds_all": build_times, "kernel_seconds_all": kernel_times,
        "planning_seconds": min(planning), **memory, "targets": TARGETS,
        "meets": {"ratio": build_s / kernel_s <= TARGETS["ratio_max"],
                  "peak_memory": memory["peak_rss_gib"] < TARGETS["peak_memory_gib_max"],
                  "planning": min(planning) < TARGETS["planning_seconds_max"]},
        "machine": {"torch_threads": torch.get_num_threads(),
                    "max_rss_gib_this_process": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20},
    }
