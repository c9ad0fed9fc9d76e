"""Stage 5a, ``expand``: the merged static cloud, built once, and its warp
(with the moving points of the source frame, paper, Sec. 3.3, Eq. 8) into
every trajectory view, with the invisible mask and warped depth, and into
every evaluation view (the warp the prior fills for the warp + prior
predictions)."""

import time

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor

from pastel_core.artifacts.expand import ExpandArtifact, ExpandStats, WarpedSplit, WarpedTrajectory
from pastel_core.artifacts.models import MediaType, SceneArtifact, SplitArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.errors import StageError, naming_scene
from pastel_core.expand.cloud import publish_static_cloud
from pastel_core.expand.points import Frames, StaticCloudStats, auto_voxel_size, merge_static_cloud, moving_points
from pastel_core.expand.warp import SplatPoints, WarpedView, splat_points
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fileio.video import write_lossless_video, write_mp4
from pastel_core.stages import NOT_IN_CACHE_KEY


class ExpandConfig(BaseModel):
    """Comprehensive view expansion."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    voxel_size_m: float | None = Field(None, gt=0, description="Voxel of the merged static cloud; None: automatic.")
    voxel_pixels: float = Field(1.0, gt=0, description="Automatic voxel: this many source pixels at median depth.")
    outlier_neighbours: int = Field(20, ge=0, description="Statistical outlier removal: neighbours (0 = off).")
    outlier_std_ratio: float = Field(3.0, gt=0, description="Statistical outlier removal: std ratio (2.0 removed "
                                     "real far points of sparse regions: 0.7% of demo seed 0's own view).")
    footprint_coverage: float = Field(1.5, gt=0, description="Splat width in units of a point's projected spacing.")
    max_footprint_px: int = Field(3, ge=0, le=8, description="Largest splat half-width in pixels.")
    chunk_frames: int = Field(16, ge=1, description="Frames merged at once (bounds memory). Each chunk is "
                                                    "voxel-averaged before the chunks are, so the cloud "
                                                    "depends on it: it is in the cache key.")
    preview_fps: float = Field(10.0, gt=0, json_schema_extra=NOT_IN_CACHE_KEY,
                               description="Frame rate of the MP4 previews (not in the cache key).")
    merge_static: bool = Field(True, description="Eq. 8: warp the static points of all frames; False: only frame "
                                                 "t_l's own points (Table 4, 'w/o view expansion').")


def load_frames(scene: SceneArtifact, store: ArtifactStore) -> Frames:
    """The training frames the expansion reads (memory maps)."""
    train = scene.splits["train"]
    if train.depth_m is None or train.rgb is None:
        raise StageError(f"scene {scene.source.name}: view expansion needs training RGB and depth")
    return Frames(
        rgb=store.get_array(train.rgb, mmap=True), depth_m=store.get_array(train.depth_m, mmap=True),
        dynamic_mask=None if train.dynamic_mask is None else store.get_array(train.dynamic_mask, mmap=True),
        cam_from_world=torch.from_numpy(store.get_array(train.cam_from_world)),
        intrinsics=torch.from_numpy(store.get_array(train.intrinsics)),
    )


def static_cloud(frames: Frames, cfg: ExpandConfig) -> tuple[SplatPoints, StaticCloudStats]:
    """The merged static cloud with the configured (or automatic) voxel."""
    voxel = cfg.voxel_size_m or auto_voxel_size(frames, cfg.voxel_pixels)
    return merge_static_cloud(frames, voxel, cfg.chunk_frames, cfg.outlier_neighbours, cfg.outlier_std_ratio)


def splat_view(points: SplatPoints, cam_from_world: Tensor, K: Tensor, width: int, height: int,
               cfg: ExpandConfig) -> WarpedView:
    """One warped view with the configured footprints."""
    return splat_points(points, cam_from_world, K, width, height, coverage=cfg.footprint_coverage,
                        max_radius_px=cfg.max_footprint_px)


def warp_points(frames: Frames, static: SplatPoints, t: int, cached: tuple[int, SplatPoints] | None,
                cfg: ExpandConfig) -> tuple[SplatPoints, tuple[int, SplatPoints]]:
    """The points warped into a view at source frame t: the static cloud with frame t's moving points (only
    frame t's own points without ``merge_static``); ``cached`` keeps the last frame's moving points, as views
    often visit source frames in order."""
    if cached is None or cached[0] != t:
        cached = (t, moving_points(frames, t, static_too=not cfg.merge_static))
    return (SplatPoints.concat([static, cached[1]]) if cfg.merge_static else cached[1]), cached


def warp_split(split: SplitArtifact, train: SplitArtifact, frames: Frames, static: SplatPoints, cfg: ExpandConfig,
               store: ArtifactStore) -> WarpedSplit:
    """Each evaluation view warped at the training frame nearest its time."""
    cams, Ks = store.get_array(split.cam_from_world), store.get_array(split.intrinsics)
    rgb = np.zeros((split.num_frames, split.height, split.width, 3), np.uint8)
    valid = np.zeros((split.num_frames, split.height, split.width), bool)
    cached = None
    for i, t in enumerate(split.time_ids):
        points, cached = warp_points(frames, static, train.nearest_frame(t), cached, cfg)
        view = splat_view(points, torch.from_numpy(cams[i]), torch.from_numpy(Ks[i]), split.width, split.height, cfg)
        rgb[i], valid[i] = view.rgb.numpy(), view.valid.numpy()
    return WarpedSplit(rgb=store.put_array(rgb, f"{split.name} warped uint8 [N, H, W, 3], 0 = invalid"),
                       valid=store.put_array(valid, f"{split.name} warped validity bool [N, H, W]"))


def evaluation_splits(scene: SceneArtifact) -> list[SplitArtifact]:
    """The splits besides ``train`` whose cameras are known: the views the evaluation scores."""
    return [s for name, s in scene.splits.items()
            if name != "train" and s.cam_from_world is not None and s.intrinsics is not None]


def expand_stage(scene: SceneArtifact, plan: TrajectoryArtifact, cfg: ExpandConfig,
                 store: ArtifactStore) -> ExpandArtifact:
    start = time.perf_counter()
    frames = load_frames(scene, store)
    with naming_scene(scene.source.name):
        static, cloud_stats = static_cloud(frames, cfg)
    cloud = publish_static_cloud(static, cloud_stats, store)
    cached = None
    splatted = 0
    records = []
    for record in plan.trajectories:
        poses = torch.from_numpy(store.get_array(record.cam_from_world))
        Ks = torch.from_numpy(store.get_array(record.intrinsics))
        steps = len(poses)
        shape = (steps, record.height_px, record.width_px)
        rgb = np.zeros((*shape, 3), np.uint8)
        valid = np.zeros(shape, bool)
        depth = np.zeros(shape, np.float32)
        for step, t in enumerate(record.source_frames):
            points, cached = warp_points(frames, static, t, cached, cfg)
            view = splat_view(points, poses[step], Ks[step], record.width_px, record.height_px, cfg)
            rgb[step], valid[step], depth[step] = view.rgb.numpy(), view.valid.numpy(), view.depth_m.numpy()
            splatted += len(points.points_in_world)
        preview = np.where(valid[..., None], rgb, 0).astype(np.uint8)
        records.append(WarpedTrajectory(
            index=record.index,
            rgb=store.put_array(rgb, "warped RGB uint8 [L, H, W, 3], 0 = invalid"),
            valid=store.put_array(valid, "warped validity bool [L, H, W]"),
            depth_m=store.put_array(depth, "warped z-depth float32 [L, H, W], metres, 0 = invalid"),
            video=store.put_file(MediaType.MKV, lambda p, v=preview: write_lossless_video(p, v, cfg.preview_fps),
                                 "warped video, lossless"),
            preview=store.put_file(MediaType.MP4, lambda p, v=preview: write_mp4(p, v, cfg.preview_fps),
                                   "warped video preview"),
            invisible_fraction=tuple(float(x) for x in 1.0 - valid.reshape(steps, -1).mean(1)),
        ))
    evaluation = {split.name: warp_split(split, scene.splits["train"], frames, static, cfg, store)
                  for split in evaluation_splits(scene)}
    stats = ExpandStats(num_static_points=cloud_stats.num_static_points, num_after_voxels=cloud_stats.num_after_voxels,
                        num_static_cloud=cloud_stats.num_after_outliers, voxel_size_m=cloud_stats.voxel_size_m,
                        points_splatted=splatted, seconds=time.perf_counter() - start)
    return ExpandArtifact(static_cloud=cloud, trajectories=tuple(records), evaluation=evaluation, stats=stats)
