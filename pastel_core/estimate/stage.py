"""The estimate stage: complete a scene with what its dataset did not ship.

Order: cameras (poses and intrinsics, pycolmap), then depth (a plane sweep
filled with the SfM points), then dynamic masks (which need all three), then
the residual-flow self-check of what was estimated (``selfcheck.py``). Each
quantity the dataset has is kept unless the config asks for an estimate
(``poses="colmap"`` on a scene with poses re-estimates them, which is how pose
accuracy is measured on scenes with ground truth). What was estimated, and by
which backend, is recorded in ``SceneArtifact.estimated``; a scene that needs
nothing comes out unchanged, so later stages keep their cache.
"""

import logging
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import FocalVerdict, SceneArtifact, SplitArtifact
from pastel_core.errors import StageError
from pastel_core.estimate.accuracy import rotation_angles_deg
from pastel_core.estimate.depth import PlaneSweepConfig, multiview_depth
from pastel_core.estimate.flow import make_flow
from pastel_core.estimate.focal import (
    FocalCheckConfig,
    judge_focal,
    no_fallback_error,
    pinhole_from_fov,
    plausible_focal,
    subset_focals,
)
from pastel_core.estimate.learned_depth import LearnedDepth, align_video, metric_scale
from pastel_core.estimate.masks import dynamic_masks
from pastel_core.estimate.poses import ColmapConfig, PoseResult, estimate_poses
from pastel_core.estimate.rotation import rotation_only_poses
from pastel_core.estimate.selfcheck import camera_check
from pastel_core.evaluate.holdout import HoldoutConfig, holdout_indices, split_holdout
from pastel_core.fileio.store import ArtifactStore
from pastel_core.stages import Progress

log = logging.getLogger(__name__)


class EstimateConfig(BaseModel):
    """Backends of the estimate stage (docs/inputs.md)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    poses: Literal["auto", "dataset", "colmap"] = Field(
        "auto", description="Camera poses: the dataset's (auto, when it has them) or pycolmap SfM.")
    dynamic_mask: Literal["auto", "dataset", "flow", "none"] = Field(
        "auto", description="Dynamic masks: the dataset's (auto, when present), flow vs camera motion, or none.")
    depth: Literal["auto", "dataset", "planesweep", "learned"] = Field(
        "auto", description="Training depth: the dataset's (auto, when present), a plane sweep over "
                            "neighbouring frames filled with the SfM points, or a learned monocular model "
                            "(depth_model_dir) aligned to the SfM points.")
    depth_model_dir: Path | None = Field(None, description="Local transformers depth model (save_pretrained "
                                                           "folder: config.json, model.safetensors).")
    flow: Literal["dis", "raft"] = Field("dis", description="Optical flow backend of the dynamic masks.")
    weights_dir: Path | None = Field(None, description="Folder of local model weights for learned backends "
                                                       "(RAFT: raft_large_C_T_SKHT_V2-ff5fadd5.pth).")
    mask_gaps: tuple[int, ...] = Field((2, 4), description="Frame gaps the masks compare flow over, both ways.")
    mask_tau_px: float = Field(0.5, gt=0, description="Flow residual (px) below which a pixel is static.")
    mask_tau_rel: float = Field(0.05, ge=0, description="... or below this fraction of the camera-motion flow.")
    mask_depth_tolerance: float = Field(0.0, ge=0, description="The masks' residual is to the flows of a static "
                                                               "point with depth within this factor (1 + e) of "
                                                               "the dataset's depth.")
    mask_estimated_depth_tolerance: float = Field(1.0, ge=0, description="... of estimated depth (plane sweep, "
                                                                         "learned, constant), wrong on moving "
                                                                         "objects.")
    mask_segment_fraction: float = Field(0.3, ge=0, le=1, description="Depth segments with at least this "
                                                                      "fraction of moving pixels are moving "
                                                                      "(0 = a closing instead); not with "
                                                                      "plane-sweep depth, whose segments leak.")
    colmap: ColmapConfig = Field(ColmapConfig(), description="pycolmap structure from motion.")
    focal_check: FocalCheckConfig = Field(FocalCheckConfig(), description="Checks of a self-calibrated focal "
                                                                          "length (focal.py).")
    static_camera_deg: float = Field(1.0, ge=0, description="With the rotation-only fallback, a clip whose views "
                                                            "turn less than this is a static camera: an error.")
    rotation_fallback: bool = Field(True, description="When SfM cannot register the clip, model a camera that "
                                                      "only rotates (chained homographies, constant depth).")
    planesweep: PlaneSweepConfig = Field(PlaneSweepConfig(), description="Plane-sweep multi-view depth.")
    self_check: bool = Field(True, description="Measure the residual flow of estimated cameras and depth "
                                               "(selfcheck.py) and flag cameras not to be trusted.")
    self_check_max_relative: float = Field(0.005, gt=0, le=1, description="Median residual flow, as a fraction "
                                                                          "of the longer image side, above which "
                                                                          "the cameras are not trusted.")
    self_check_min_used: float = Field(0.3, ge=0, le=1, description="Fraction of the pixels the residual must be "
                                                                    "measured on (static, consistent flow) for the "
                                                                    "cameras to be trusted.")


def _replace(split: SplitArtifact, **refs) -> SplitArtifact:
    return split.model_copy(update=refs)


def _checked(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore) -> SceneArtifact:
    """``scene`` with the residual-flow check of its training cameras and depth (``selfcheck.py``)."""
    train = scene.splits["train"]
    get = lambda ref: None if ref is None else np.asarray(store.get_array(ref, mmap=True))  # noqa: E731
    check = camera_check(get(train.rgb), get(train.depth_m), get(train.intrinsics), get(train.cam_from_world),
                         get(train.dynamic_mask), make_flow(cfg.flow, cfg.weights_dir), cfg.self_check_max_relative,
                         cfg.self_check_min_used)
    (log.info if check.trusted else log.warning)("scene %s: cameras %s", scene.source.name, check.summary)
    return scene.model_copy(update={"camera_check": check})


def _confirm_focal(scene: SceneArtifact, cfg: EstimateConfig, rgb: np.ndarray, moving: np.ndarray | None,
                   result: PoseResult, estimated: dict[str, str]) -> tuple[PoseResult, FocalVerdict, np.ndarray | None]:
    """The self-calibrated focal length checked (``focal.py``). When it is not confident and the user gave a
    field of view, SfM runs again with it fixed. Returns (result, verdict, the intrinsics now fixed or None)."""
    train, hint = scene.splits["train"], scene.fov_hint_deg
    focal = float(result.intrinsics[0, 0, 0])
    checked = plausible_focal(focal, train.width, cfg.focal_check)  # an implausible one needs no subsets
    verdict = judge_focal(focal, train.width, subset_focals(rgb, moving, cfg.colmap, cfg.focal_check,
                                                            scene.source.name) if checked else [], cfg.focal_check)
    if verdict.confident or hint is None:
        return result, verdict, None
    log.warning("scene %s: the self-calibrated focal length %.1f px cannot be trusted: %s; using the given field "
                "of view ingest.casual.fov_deg = %g deg instead", scene.source.name, focal, verdict.reason, hint)
    known_K = pinhole_from_fov(hint, train.width, train.height, len(rgb))
    estimated["intrinsics"] = f"ingest.casual.fov_deg = {hint:g} (self-calibration: {verdict.reason})"
    return (estimate_poses(rgb, known_K, cfg.colmap, scene.source.name, moving),
            verdict.model_copy(update={"used": f"ingest.casual.fov_deg = {hint:g} deg"}), known_K)


def _rotation_only(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, rgb: np.ndarray,
                   known_K: np.ndarray | None, why: str, progress) -> SceneArtifact:
    """The scene as shot by a camera that only rotates (``estimate/rotation.py``), when SfM failed."""
    log.warning("%s; falling back to a camera that only rotates", why)
    result = rotation_only_poses(rgb, known_K, scene.source.name)
    rotations = result.cam_from_world[:, :3, :3]
    span_deg = float(rotation_angles_deg(rotations, np.broadcast_to(rotations[0], rotations.shape)).max())
    if span_deg < cfg.static_camera_deg:
        raise StageError(f"scene {scene.source.name}: the camera does not move (structure from motion found no "
                         f"parallax and the views turn by {span_deg:.2f} deg at most over {len(rgb)} frames): "
                         "nothing beyond the first view can be reconstructed; a static camera needs the scene's "
                         "depth and poses (DyCheck, Kubric-4D)")
    depth = np.ones(rgb.shape[:3], np.float32)
    train = scene.splits["train"]
    updates = {
        "cam_from_world": store.put_array(result.cam_from_world, "cam_from_world float64 [N, 4, 4], OpenCV, "
                                                                 "rotation only (centres at the origin)"),
        "intrinsics": store.put_array(result.intrinsics, "K float64 [N, 3, 3], pixel centres at 0"),
        "depth_m": store.put_array(depth, "z-depth float32 [N, H, W], constant 1 scene unit (rotation only)"),
    }
    estimated = {**scene.estimated, "poses": f"rotation-only fallback ({why.split(': ', 1)[-1].split(';')[0]}; "
                                             f"median homography inliers {np.median(result.inlier_fractions):.0%}, "
                                             f"{result.num_held} pairs held)",
                 "depth": "constant (rotation only)"}
    if known_K is None:
        estimated["intrinsics"] = "default focal 1.2 x longer side"
    if train.dynamic_mask is None and cfg.dynamic_mask in ("auto", "flow"):
        flow = make_flow(cfg.flow, cfg.weights_dir)
        masks = dynamic_masks(rgb, depth, result.intrinsics, result.cam_from_world, flow, gaps=cfg.mask_gaps,
                              tau_px=cfg.mask_tau_px, tau_rel=cfg.mask_tau_rel,
                              depth_tolerance=cfg.mask_estimated_depth_tolerance, segment_fraction=0.0,
                              progress=progress)  # constant depth has no segments
        updates["dynamic_mask"] = store.put_array(masks, "dynamic mask bool [N, H, W], True = moving object "
                                                         f"(flow '{cfg.flow}' vs camera rotation)")
        estimated["dynamic_mask"] = f"flow-{cfg.flow}"
    stats = scene.stats.model_copy(update={"depth_valid_fraction": 1.0, "dynamic_fraction": float(
        store.get_array(updates["dynamic_mask"]).mean()) if "dynamic_mask" in updates else None})
    out = scene.model_copy(update={"splits": {**scene.splits, "train": _replace(train, **updates)},
                                   "estimated": estimated, "metric_scale": False, "stats": stats,
                                   "poses_method": "rotation_only", "registered_fraction": 0.0})
    return _checked(out, cfg, store) if cfg.self_check else out


def estimate_stage(scene: SceneArtifact, cfg: EstimateConfig, holdout_cfg: HoldoutConfig, store: ArtifactStore,
                   progress: Progress | None = None) -> SceneArtifact:
    """The scene with cameras, depth and dynamic masks present for its training split.

    With ``holdout_cfg.every`` (the holdout protocol, ``evaluate/holdout.py``), those frames are moved into
    the ``holdout`` split at the end, with their cameras and masks; no training frame's plane-sweep depth
    matched against them.
    """
    every = holdout_cfg.every
    held = () if every is None else holdout_indices(scene.splits["train"].num_frames, every)
    completed = _complete(scene, cfg, store, progress, frozenset(held))
    return completed if every is None else split_holdout(completed, every, store)


def _complete(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, progress: Progress | None,
              held: frozenset[int]) -> SceneArtifact:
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
    if cfg.depth == "dataset" and train.depth_m is None:
        raise StageError(f"scene {scene.source.name}: estimate.depth='dataset' but the dataset has no training "
                         "depth; use 'auto' or 'planesweep'")
    sparse = None
    poses_from: dict[str, object] = {}
    if cfg.poses == "colmap" or (cfg.poses == "auto" and needs_poses):
        known_K = None if train.intrinsics is None else store.get_array(train.intrinsics)
        hint = scene.fov_hint_deg if known_K is None else None
        verdict = None
        try:
            moving = None if train.dynamic_mask is None else np.asarray(store.get_array(train.dynamic_mask, mmap=True))
            result = estimate_poses(np.asarray(rgb), known_K, cfg.colmap, scene.source.name, moving)
            if known_K is None and cfg.focal_check.enabled:
                result, verdict, known_K = _confirm_focal(scene, cfg, np.asarray(rgb), moving, result, estimated)
        except StageError as exc:
            if not cfg.rotation_fallback or train.depth_m is not None or cfg.depth == "learned":
                raise  # the fallback's constant depth would silently replace what was asked for
            if known_K is None and hint is not None:
                known_K = pinhole_from_fov(hint, train.width, train.height, len(rgb))
                estimated["intrinsics"] = f"ingest.casual.fov_deg = {hint:g}"
            return _rotation_only(scene.model_copy(update={"estimated": estimated}), cfg, store, np.asarray(rgb),
                                  known_K, str(exc), progress)
        if verdict is not None and not verdict.confident and known_K is None:
            if not verdict.plausible:
                raise no_fallback_error(scene.source.name, verdict)
            log.warning("scene %s: the self-calibrated focal length %.1f px is not confirmed: %s; give "
                        "ingest.casual.fov_deg to fall back to the camera's field of view", scene.source.name,
                        verdict.focal_px, verdict.reason)
        sparse = result.sparse
        poses_from = {"poses_method": "colmap", "registered_fraction": result.num_registered / len(rgb),
                      "focal_check": verdict}
        updates["cam_from_world"] = store.put_array(result.cam_from_world, "cam_from_world float64 [N, 4, 4], "
                                                    "OpenCV, SfM scene units (arbitrary scale)")
        updates["intrinsics"] = store.put_array(result.intrinsics, "K float64 [N, 3, 3], pixel centres at 0")
        estimated["poses"] = f"colmap ({result.num_registered}/{len(rgb)} registered, "
        estimated["poses"] += f"{result.num_points} points, {result.reprojection_px:.2f} px)"
        if known_K is None:
            estimated["intrinsics"] = "colmap" if verdict is None else (
                f"colmap ({'confident' if verdict.confident else 'not confirmed'}: {verdict.reason})")
        metric = False
        if train.depth_m is None:
            # no metric depth: normalise the arbitrary SfM scale to a median sparse depth of 1 scene unit, so
            # scale-dependent defaults downstream see a scene of the usual size whatever COLMAP picked
            unit = result.median_sparse_depth()
            updates["cam_from_world"] = store.put_array(result.scaled(1.0 / unit), "cam_from_world float64 "
                                                        "[N, 4, 4], OpenCV, SfM units (median sparse depth 1)")
            sparse = [(uv, z / unit) for uv, z in sparse]
        else:
            # the dataset's depth fixes the SfM scale (metric when it is): median ratio over the sparse points
            scale = result.metric_scale_from(store.get_array(train.depth_m, mmap=True))
            updates["cam_from_world"] = store.put_array(result.scaled(scale), "cam_from_world float64 [N, 4, 4], "
                                                        "OpenCV, the dataset's depth units (SfM scaled to it)")
            metric = scene.metric_scale
            sparse = [(uv, z * scale) for uv, z in sparse]
            estimated["poses"] += f", scaled x{scale:.4g} to the dataset's depth"
    depth_ref = train.depth_m
    swept = False  # plane-sweep depth: wrong on moving objects, so the masks tolerate it and skip its segments
    if cfg.depth == "learned":
        if sparse is None:
            raise StageError(f"scene {scene.source.name}: learned depth is aligned to the SfM points, and the poses "
                             "came from the dataset; set estimate.poses='colmap'")
        model = LearnedDepth(cfg.depth_model_dir)
        predictions = [model(np.asarray(rgb[i])) for i in range(len(rgb))]
        if model.kind == "metric":
            factor = float(np.median([metric_scale(p, uv, z) for p, (uv, z) in zip(predictions, sparse, strict=True)
                                      if (z > 0).any()]))
            pose_ref = updates.get("cam_from_world", train.cam_from_world)
            poses = store.get_array(pose_ref).copy()
            poses[:, :3, 3] *= factor
            updates["cam_from_world"] = store.put_array(poses, "cam_from_world float64 [N, 4, 4], OpenCV, metres "
                                                               "(SfM scaled to the learned metric depth)")
            depth, metric = np.stack(predictions), True
        else:
            depth = align_video(predictions, sparse)
        unit = "metres" if metric else "SfM scene units"
        depth_ref = updates["depth_m"] = store.put_array(depth.astype(np.float32),
                                                         f"z-depth float32 [N, H, W], {unit}, learned")
        estimated["depth"] = f"learned ({Path(cfg.depth_model_dir).name}, {model.kind}, aligned to SfM)"
    elif cfg.depth == "planesweep" or (cfg.depth == "auto" and depth_ref is None):
        near_far = (scene.near_m, scene.far_m) if scene.near_m and scene.far_m else None
        if sparse is None and near_far is None:
            raise StageError(f"scene {scene.source.name}: plane-sweep depth needs the SfM points or the "
                             "dataset's near/far bounds, and it has neither; set estimate.poses='colmap'")
        pose_ref = updates.get("cam_from_world", train.cam_from_world)
        k_ref = updates.get("intrinsics", train.intrinsics)
        depth, confident = multiview_depth(np.asarray(rgb), store.get_array(k_ref), store.get_array(pose_ref),
                                           sparse, cfg.planesweep, progress, near_far=near_far, excluded=held)
        unit = "metres" if metric else "SfM scene units"
        depth_ref = updates["depth_m"] = store.put_array(depth, f"z-depth float32 [N, H, W], {unit}, plane sweep")
        estimated["depth"] = f"planesweep ({confident.mean():.0%} confident, rest filled)"
        swept = True

    use_dataset_masks = cfg.dynamic_mask in ("auto", "dataset") and train.dynamic_mask is not None
    if cfg.dynamic_mask == "flow" or (cfg.dynamic_mask == "auto" and not use_dataset_masks):
        pose_ref = updates.get("cam_from_world", train.cam_from_world)
        k_ref = updates.get("intrinsics", train.intrinsics)
        masks = dynamic_masks(np.asarray(rgb), np.asarray(store.get_array(depth_ref, mmap=True)),
                              store.get_array(k_ref), store.get_array(pose_ref),
                              make_flow(cfg.flow, cfg.weights_dir), gaps=cfg.mask_gaps, tau_px=cfg.mask_tau_px,
                              tau_rel=cfg.mask_tau_rel,
                              depth_tolerance=cfg.mask_estimated_depth_tolerance if "depth_m" in updates
                              else cfg.mask_depth_tolerance,
                              segment_fraction=0.0 if swept else cfg.mask_segment_fraction, progress=progress)
        updates["dynamic_mask"] = store.put_array(masks, "dynamic mask bool [N, H, W], True = moving object "
                                                         f"(flow '{cfg.flow}' vs camera motion)")
        estimated["dynamic_mask"] = f"flow-{cfg.flow}"
    if not updates:
        return scene
    splits = {**scene.splits, "train": _replace(train, **updates)}
    stats = scene.stats
    if "dynamic_mask" in updates:
        stats = stats.model_copy(update={"dynamic_fraction": float(store.get_array(updates["dynamic_mask"]).mean())})
    if "depth_m" in updates:
        stats = stats.model_copy(update={"depth_valid_fraction": 1.0})
    out = scene.model_copy(update={"splits": splits, "estimated": estimated, "metric_scale": metric,
                                   "stats": stats, **poses_from})
    geometry_estimated = "cam_from_world" in updates or "depth_m" in updates
    return _checked(out, cfg, store) if cfg.self_check and geometry_estimated else out
