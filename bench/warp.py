"""``pastel bench warp``: the view expansion's splatting over every view of
the ``bench`` scene's trajectories (8 x 49 views), against its irreducible
kernels on the same points, measured side by side, view by view.

Kernels per view: one 3x4 projection of the view's points (``torch.addmm``)
and one ``scatter_reduce`` (amin) of their depths into the target image
(float32, indices computed beforehand, untimed). Target: splat /
kernels <= 4.
"""

import tempfile
import time
from pathlib import Path

import torch

from bench.scenes import bench_scene
from pastel_core.expand.points import moving_points
from pastel_core.expand.stage import ExpandConfig, load_frames, splat_view, static_cloud
from pastel_core.expand.warp import SplatPoints
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.trajectory.config import TrajectoryConfig
from pastel_core.trajectory.stage import trajectory_stage

TARGETS = {"ratio_max": 4.0}


def _kernels(points: SplatPoints, cam_from_world: torch.Tensor, K: torch.Tensor, width: int, height: int) -> float:
    rot, trans = cam_from_world[:3, :3].float(), cam_from_world[:3, 3].float()
    p = torch.addmm(trans, points.points_in_world, rot.T)
    z = p[:, 2]
    col = torch.floor(p[:, 0] / z * float(K[0, 0]) + float(K[0, 2]) + 0.5)
    row = torch.floor(p[:, 1] / z * float(K[1, 1]) + float(K[1, 2]) + 0.5)
    ok = (z > 1e-3) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    idx = torch.where(ok, row * width + col, width * height).long()
    depth = z.contiguous()
    buffer = torch.empty(width * height + 1, dtype=torch.float32)
    start = time.perf_counter()
    torch.addmm(trans, points.points_in_world, rot.T)
    buffer.fill_(torch.inf).scatter_reduce_(0, idx, depth, "amin")
    return time.perf_counter() - start


def bench_warp(scene: Path | None = None, max_trajectories: int | None = None) -> dict:
    cfg = ExpandConfig()
    with tempfile.TemporaryDirectory(prefix="pastel-bench-warp-") as tmp:
        tmp = Path(tmp)
        scene = bench_scene(scene, tmp)
        store = ArtifactStore(StoreSpec(root=tmp / "store"))
        art = ingest_stage(describe_scene(scene), IngestConfig(), store)
        pano = panorama_stage(art, PanoramaConfig(), store)
        plan = trajectory_stage(art, pano, TrajectoryConfig(compare_baselines=False), store)
        frames = load_frames(art, store)
        start = time.perf_counter()
        static, stats = static_cloud(frames, cfg)
        merge_seconds = time.perf_counter() - start
        splat_s = kernel_s = 0.0
        points = views = 0
        for record in plan.trajectories[:max_trajectories]:
            poses = torch.from_numpy(store.get_array(record.cam_from_world))
            Ks = torch.from_numpy(store.get_array(record.intrinsics))
            for step, t in enumerate(record.source_frames):
                pts = SplatPoints.concat([static, moving_points(frames, t)])
                t0 = time.perf_counter()
                splat_view(pts, poses[step], Ks[step], record.width_px, record.height_px, cfg)
                splat_s += time.perf_counter() - t0
                kernel_s += _kernels(pts, poses[step], Ks[step], record.width_px, record.height_px)
                points += len(pts.points_in_world)
                views += 1
        size = [plan.trajectories[0].width_px, plan.trajectories[0].height_px]
    ratio = splat_s / kernel_s
    return {
        "benchmark": "warp", "views": views, "image_wh": size, "points_splatted": points,
        "static_cloud_points": stats.num_after_outliers, "static_pixels": stats.num_static_points,
        "voxel_size_m": stats.voxel_size_m, "merge_seconds": merge_seconds,
        "splat_seconds": splat_s, "kernel_seconds": kernel_s, "ratio": ratio,
        "points_per_second": points / splat_s, "targets": TARGETS, "meets": {"ratio": ratio <= TARGETS["ratio_max"]},
        "machine": {"torch_threads": torch.get_num_threads()},
    }
