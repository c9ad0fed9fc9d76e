"""The estimate stage: complete a scene with what its dataset did not ship.

Order: cameras (poses and intrinsics), then depth, then dynamic masks (which
need both). Each quantity the dataset has is kept unless the config asks for
an estimate (``poses="colmap"`` on a scene with poses re-estimates them, which
is how pose accuracy is measured on scenes with ground truth). What was
estimated, and by which backend, is recorded in ``SceneArtifact.estimated``; a
scene that needs nothing comes out unchanged, so later stages keep their cache.
"""

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneArtifact, SplitArtifact
from pastel_core.errors import StageError
from pastel_core.estimate.flow import make_flow
from pastel_core.estimate.masks import dynamic_masks
from pastel_core.estimate.poses import ColmapConfig, estimate_poses
from pastel_core.fileio.store import ArtifactStore


class EstimateConfig(BaseModel):
    """Backends of the estimate stage (shared/notes/estimators.md)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    poses: Literal["auto", "dataset", "colmap"] = Field(
        "auto", description="Camera poses: the dataset's (auto, when it has them) or pycolmap SfM.")
    dynamic_mask: Literal["auto", "dataset", "flow", "none"] = Field(
        "auto", description="Dynamic masks: the dataset's (auto, when present), flow vs camera motion, or none.")
    flow: Literal["dis", "raft"] = Field("dis", description="Optical flow backend of the dynamic masks.")
    weights_dir: Path | None = Field(None, description="Folder of local model weights for learned backends "
                                                       "(RAFT: raft_large_C_T_SKHT_V2-ff5fadd5.pth).")
    mask_gaps: tuple[int, ...] = Field((1, 2, 4), description="Frame gaps the masks compare flow over, both ways.")
    mask_tau_px: float = Field(1.0, gt=0, description="Flow residual (px) below which a pixel is static.")
    mask_tau_rel: float = Field(0.15, ge=0, description="... or below this fraction of the camera-motion flow.")
    mask_segment_fraction: float = Field(0.3, ge=0, le=1, description="Depth segments with at least this "
                                                                      "fraction of moving pixels are moving "
                                                                      "(0 = per-pixel votes only).")
    colmap: ColmapConfig = Field(ColmapConfig(), description="pycolmap structure from motion.")


def _replace(split: SplitArtifact, **refs) -> SplitArtifact:
    return split.model_copy(update=refs)


def estimate_scene(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, progress=None) -> SceneArtifact:
    """The scene with cameras, depth and dynamic masks present for its training split."""
    train = scene.splits["train"]
    estimated = dict(scene.estimated)
    updates: dict[str, object] = {}
    metric = scene.metric_scale
    rgb = store.get_array(train.rgb, mmap=True)

    needs_poses = train.cam_from_world is None or train.intrinsics is None
    if cfg.poses == "dataset" and needs_poses:  # what the config demands is checked before any work
        raise StageError(f"scene {scene.source.name}: estimate.poses='dataset' but the dataset has no camera "
                         "poses; use 'auto' or 'colmap'")
    if cfg.dynamic_mask == "dataset" and train.dynamic_mask is None:
        raise StageError(f"scene {scene.source.name}: estimate.dynamic_mask='dataset' but the dataset has none")
    if cfg.poses == "colmap" or (cfg.poses == "auto" and needs_poses):
        known_K = None if train.intrinsics is None else store.get_array(train.intrinsics)
        result = estimate_poses(np.asarray(rgb), known_K, cfg.colmap, scene.source.name)
        updates["cam_from_world"] = store.put_array(result.cam_from_world, "cam_from_world float64 [N, 4, 4], "
                                                    "OpenCV, SfM scene units (arbitrary scale)")
        updates["intrinsics"] = store.put_array(result.intrinsics, "K float64 [N, 3, 3], pixel centres at 0")
        estimated["poses"] = f"colmap ({result.num_registered}/{len(rgb)} registered, "
        estimated["poses"] += f"{result.num_points} points, {result.reprojection_px:.2f} px)"
        if known_K is None:
            estimated["intrinsics"] = "colmap"
        metric = False
        if train.depth_m is not None and scene.metric_scale:
            # the dataset's metric depth fixes the SfM scale: median ratio over the sparse points
            scale = result.metric_scale_from(store.get_array(train.depth_m, mmap=True))
            updates["cam_from_world"] = store.put_array(result.scaled(scale), "cam_from_world float64 [N, 4, 4], "
                                                        "OpenCV, metres (SfM scaled to the dataset's depth)")
            metric = True
            estimated["poses"] += f", scaled x{scale:.4g} to the dataset's depth"
    if train.depth_m is None:
        raise StageError(f"scene {scene.source.name}: the scene has no training depth and no depth backend "
                         "is configured (the dataset must ship depth)")

    use_dataset_masks = cfg.dynamic_mask in ("auto", "dataset") and train.dynamic_mask is not None
    if cfg.dynamic_mask == "flow" or (cfg.dynamic_mask == "auto" and not use_dataset_masks):
        pose_ref = updates.get("cam_from_world", train.cam_from_world)
        k_ref = updates.get("intrinsics", train.intrinsics)
        masks = dynamic_masks(np.asarray(rgb), np.asarray(store.get_array(train.depth_m, mmap=True)),
                              store.get_array(k_ref), store.get_array(pose_ref),
                              make_flow(cfg.flow, cfg.weights_dir), gaps=cfg.mask_gaps, tau_px=cfg.mask_tau_px,
                              tau_rel=cfg.mask_tau_rel, segment_fraction=cfg.mask_segment_fraction,
                              progress=progress)
        updates["dynamic_mask"] = store.put_array(masks, "dynamic mask bool [N, H, W], True = moving object "
                                                         f"(flow '{cfg.flow}' vs camera motion)")
        estimated["dynamic_mask"] = f"flow-{cfg.flow}"
    if not updates:
        return scene
    splits = {**scene.splits, "train": _replace(train, **updates)}
    dynamic = updates.get("dynamic_mask")
    stats = scene.stats if dynamic is None else scene.stats.model_copy(
        update={"dynamic_fraction": float(store.get_array(dynamic, mmap=True).mean())})
    return scene.model_copy(update={"splits": splits, "estimated": estimated, "metric_scale": metric,
                                    "stats": stats})
