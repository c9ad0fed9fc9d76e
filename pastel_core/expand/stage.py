"""The view-expansion stage: every trajectory's warped video, invisible mask
and warped depth (paper, Sec. 3.3, Eq. 8)."""

import time

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor

from pastel_core.artifacts.expand import ExpandArtifact, ExpandStats, WarpedTrajectory
from pastel_core.artifacts.models import MediaType, SceneArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.errors import StageError
from pastel_core.expand.points import Frames, StaticCloudStats, auto_voxel_size, merge_static_cloud, moving_points
from pastel_core.expand.warp import SplatPoints, WarpedView, splat_points
from pastel_core.fileio.ply import write_ply
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fileio.video import write_lossless_video, write_mp4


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
    chunk_frames: int = Field(16, ge=1, description="Frames merged at once (bounds memory).")
    preview_fps: float = Field(10.0, gt=0, description="Frame rate of the MP4 previews.")
    merge_static: bool = Field(True, description="Eq. 8: warp the static points of all frames; False: only frame "
                                                 "t_l's own points (Table 4, 'w/o view expansion').")

    def cloud_only(self) -> "ExpandConfig":
        """This config with every field the merged static cloud does not read at its default: what the fit
        stage receives, so varying the view expansion never re-runs the fit."""
        cloud = ("voxel_size_m", "voxel_pixels", "outlier_neighbours", "outlier_std_ratio", "chunk_frames")
        return ExpandConfig(**{name: getattr(self, name) for name in cloud})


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


def expand_views_stage(scene: SceneArtifact, trajectories: TrajectoryArtifact, cfg: ExpandConfig,
                       store: ArtifactStore) -> ExpandArtifact:
    start = time.perf_counter()
    frames = load_frames(scene, store)
    static, cloud_stats = static_cloud(frames, cfg)
    cloud_ref = store.put_file(MediaType.PLY, lambda p: write_ply(p, static.points_in_world.numpy().astype(np.float64),
                                                                  static.rgb.numpy().astype(np.float64) / 255),
                               "merged static cloud, world metres")
    moving_t, moving = None, None  # steps visit source frames in order: keep the last one
    splatted = 0
    records = []
    for record in trajectories.trajectories:
        poses = torch.from_numpy(store.get_array(record.cam_from_world))
        Ks = torch.from_numpy(store.get_array(record.intrinsics))
        steps = len(poses)
        shape = (steps, record.height_px, record.width_px)
        rgb = np.zeros((*shape, 3), np.uint8)
        valid = np.zeros(shape, bool)
        depth = np.zeros(shape, np.float32)
        for step, t in enumerate(record.source_frames):
            if t != moving_t:
                moving_t, moving = t, moving_points(frames, t, static_too=not cfg.merge_static)
            points = SplatPoints.concat([static, moving]) if cfg.merge_static else moving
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
    stats = ExpandStats(num_static_points=cloud_stats.num_static_points, num_after_voxels=cloud_stats.num_after_voxels,
                        num_static_cloud=cloud_stats.num_after_outliers, voxel_size_m=cloud_stats.voxel_size_m,
                        points_splatted=splatted, seconds=time.perf_counter() - start)
    return ExpandArtifact(static_cloud=cloud_ref, trajectories=tuple(records), stats=stats)
