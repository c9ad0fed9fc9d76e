"""``pastel bench estimate``: accuracy and time of the estimators on a synthetic scene with ground truth
(the ``demo`` preset at 1x unless a DyCheck-layout scene is given).

* poses: pycolmap SfM with unknown intrinsics; ATE after a similarity
  alignment, as a fraction of the true path length (target < 2%), relative
  rotation error per frame, focal length error; and the same clip mapped
  from keyframes with the frames between them registered by PnP
  (``poses_keyframes``; by default only clips of 100 frames or more are);
* depth: plane sweep with the SfM poses, abs-rel on static pixels after the
  sparse-point scale (target < 5%);
* dynamic masks: IoU against the true masks (target > 0.75), with the true
  depth and poses, and with the SfM poses scaled to the true depth (the
  offline chain on a scene that ships depth, like Kubric-4D), and from the
  plane sweep's depth and the SfM cameras (one round), per frame and pooled
  along the flow's tracks (``mask_tracks.py``).
"""

import tempfile
import time
from pathlib import Path

import numpy as np

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.errors import StageError
from pastel_core.estimate.accuracy import depth_abs_rel, iou, trajectory_error
from pastel_core.estimate.depth import PlaneSweepConfig, multiview_depth
from pastel_core.estimate.flow import DisFlow
from pastel_core.estimate.mask_tracks import pool_along_tracks
from pastel_core.estimate.masks import dynamic_masks
from pastel_core.estimate.poses import ColmapConfig, estimate_poses
from pastel_core.scenes.dycheck import load_dycheck

TARGETS = {"ate_fraction_max": 0.02, "depth_abs_rel_max": 0.05, "mask_iou_min": 0.75}


def bench_estimate(scene: Path | None = None, factor: int = 1) -> dict:
    with tempfile.TemporaryDirectory(prefix="pastel-bench-estimate-") as tmp:
        if scene is None:
            from pastel_core.synth.generate import generate_scene

            scene = Path(tmp) / "demo"
            generate_scene(scene, "demo", seed=0)
        source = SceneSource(kind=SceneKind.DYCHECK, name=Path(scene).name, root=str(Path(scene).resolve()),
                             fingerprint="0" * 64, num_files=0, total_bytes=0)
        train = load_dycheck(source, factor, ("train",)).splits["train"]
        n = len(train.item_ids)
        rgb = np.stack([train.rgb(i) for i in range(n)])
        depth = np.stack([train.depth_m(i) for i in range(n)])
        truth_mask = np.stack([train.dynamic_mask(i) for i in range(n)])
    K, poses = train.intrinsics, train.cam_from_world

    start = time.perf_counter()
    masks_true = dynamic_masks(rgb, depth, K, poses, DisFlow())
    mask_seconds = time.perf_counter() - start
    raw = dynamic_masks(rgb, depth, K, poses, DisFlow(), segment_fraction=0.0)
    result = {
        "scene": source.name, "frames": n, "width": train.width, "height": train.height,
        "masks": {"iou_true_poses": iou(masks_true, truth_mask), "iou_pixel_votes_only": iou(raw, truth_mask),
                  "seconds": mask_seconds, "true_fraction": float(truth_mask.mean())},
        "targets": TARGETS,
    }
    start = time.perf_counter()
    try:
        sfm = estimate_poses(rgb, None, ColmapConfig(), source.name)
    except StageError as exc:  # reported, not raised: a benchmark says what failed
        result["poses"] = {"error": str(exc), "seconds": time.perf_counter() - start}
        result["meets"] = {"ate": False, "mask_iou": result["masks"]["iou_true_poses"] > TARGETS["mask_iou_min"]}
        return result
    sfm_seconds = time.perf_counter() - start
    err = trajectory_error(sfm.cam_from_world, poses)
    masks_sfm = dynamic_masks(rgb, depth, sfm.intrinsics, sfm.scaled(sfm.metric_scale_from(depth)), DisFlow())
    result["masks"]["iou_sfm_poses"] = iou(masks_sfm, truth_mask)
    start = time.perf_counter()
    estimated_depth, confident = multiview_depth(rgb, sfm.intrinsics, sfm.cam_from_world, sfm.sparse,
                                                 PlaneSweepConfig())
    scale = sfm.metric_scale_from(depth)  # the estimate is in SfM units: compare after the sparse-point scale
    result["depth"] = {"abs_rel_static": depth_abs_rel(estimated_depth, depth, ~truth_mask, scale),
                       "abs_rel_moving": depth_abs_rel(estimated_depth, depth, truth_mask, scale),
                       "confident_fraction": float(confident.mean()),
                       "seconds_per_frame": (time.perf_counter() - start) / n}
    per_frame = dynamic_masks(rgb, estimated_depth, sfm.intrinsics, sfm.cam_from_world, DisFlow(),
                              depth_tolerance=1.0, segment_fraction=0.0)
    start = time.perf_counter()
    pooled = pool_along_tracks(per_frame, rgb, DisFlow())
    result["masks"].update(iou_estimated_per_frame=iou(per_frame, truth_mask), iou_estimated_tracks=iou(
        pooled, truth_mask), tracks_seconds_per_frame=(time.perf_counter() - start) / n)
    result["poses"] = {"registered": sfm.num_registered, "mapped": int(sfm.mapped.sum()), "by_pnp": sfm.num_pnp,
                       "points": sfm.num_points,
                       "reprojection_px": sfm.reprojection_px, "ate_m": err.ate_rms, "path_m": err.path_length,
                       "ate_fraction": err.ate_fraction, "relative_rotation_deg": err.rotation_deg,
                       "focal_error": float(sfm.intrinsics[0, 0, 0] / K[0, 0, 0] - 1), "seconds": sfm_seconds}
    result["poses_keyframes"] = _keyframed(rgb, poses, K, source.name)
    result["meets"] = {"ate": err.ate_fraction < TARGETS["ate_fraction_max"],
                       "depth": result["depth"]["abs_rel_static"] < TARGETS["depth_abs_rel_max"],
                       "mask_iou": result["masks"]["iou_true_poses"] > TARGETS["mask_iou_min"]}
    return result


def _keyframed(rgb: np.ndarray, poses: np.ndarray, K: np.ndarray, name: str) -> dict:
    """The same SfM with the clip matched sequentially and mapped from keyframes whatever its length (by default
    only clips of 100 frames or more are), the frames between them registered by PnP."""
    cfg = ColmapConfig(exhaustive_max_frames=2, keyframe_min_frames=2)
    start = time.perf_counter()
    try:
        sfm = estimate_poses(rgb, None, cfg, name)
    except StageError as exc:
        return {"error": str(exc), "seconds": time.perf_counter() - start}
    err = trajectory_error(sfm.cam_from_world, poses)
    return {"registered": sfm.num_registered, "mapped": int(sfm.mapped.sum()), "by_pnp": sfm.num_pnp,
            "ate_fraction": err.ate_fraction, "focal_error": float(sfm.intrinsics[0, 0, 0] / K[0, 0, 0] - 1),
            "seconds": time.perf_counter() - start}
