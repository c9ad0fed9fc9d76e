"""The estimate stage: complete a scene with what its dataset did not ship.

Order: cameras (poses and intrinsics, pycolmap), then depth (a plane sweep
filled with the SfM points), then dynamic masks (which need all three), each
by its resolver (``resolvers.py``). When all three are estimated, they run
again with SfM's features kept off the moving regions (``mask_rounds``), then
the residual-flow self-check of what was estimated (``selfcheck.py``). Each
quantity the dataset has is kept unless the config asks for an estimate
(``poses="colmap"`` on a scene with poses re-estimates them, which is how pose
accuracy is measured on scenes with ground truth). What was estimated, and by
which backend, is recorded in ``SceneArtifact.estimated``; a scene that needs
nothing comes out unchanged, so later stages keep their cache.
"""

import logging

import cv2
import numpy as np

from pastel_core.artifacts.models import SceneArtifact, SplitArtifact
from pastel_core.errors import StageError
from pastel_core.estimate.accuracy import iou, rotation_angles_deg
from pastel_core.estimate.config import EstimateConfig
from pastel_core.estimate.flow import make_flow
from pastel_core.estimate.focal import pinhole_from_fov
from pastel_core.estimate.masks import dynamic_masks
from pastel_core.estimate.poses import PoseResult, RegistrationError
from pastel_core.estimate.resolvers import (
    Estimates,
    poses_wanted,
    refuse_impossible,
    resolve_depth,
    resolve_masks,
    resolve_poses,
)
from pastel_core.estimate.rotation import (
    MIN_MATCHES,
    MIN_PAIRS,
    Parallax,
    clip_parallax,
    rotation_only_poses,
    sift_features,
)
from pastel_core.estimate.selfcheck import camera_check
from pastel_core.evaluate.holdout import HoldoutConfig, holdout_indices, split_holdout
from pastel_core.fileio.store import ArtifactStore
from pastel_core.stages import Progress

log = logging.getLogger(__name__)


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


def _refuse_parallax(parallax: Parallax, cfg: EstimateConfig, why: str) -> None:
    """A ``StageError`` unless the clip's measured parallax says its camera only turns (``rotation.py``); a
    limit of 1 (the whole image side) turns the test off, for an unmeasured parallax too."""
    if cfg.rotation_max_parallax >= 1:
        return
    fix = ("Give the clip's cameras (a COLMAP project or a transforms.json folder), or set "
           "estimate.rotation_max_parallax=1 to model it as a turning camera anyway")
    if parallax.largest is None:
        raise StageError(f"{why}; and the camera's parallax cannot be measured (no frame gap has {MIN_PAIRS} "
                         f"pairs of frames with {MIN_MATCHES} epipolar-consistent SIFT matches: frames too small or "
                         "too blurred, see ingest.casual.max_side_px), so nothing says that the camera only turns, "
                         f"which the rotation-only fallback assumes. {fix}")
    gap, value = parallax.largest
    if value > cfg.rotation_max_parallax:
        raise StageError(f"{why}; and the camera does not only turn: its static matches {gap} frames apart leave "
                         f"a parallax of {100 * value:.2f}% of the longer side to their best homography (a camera "
                         f"that only turns leaves under {100 * cfg.rotation_max_parallax:g}%, "
                         "estimate.rotation_max_parallax), so the rotation-only fallback would misplace the frames. "
                         f"{fix}")


def _rotation_only(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, rgb: np.ndarray, why: str,
                   progress) -> SceneArtifact:
    """The scene as shot by a camera that only rotates (``estimate/rotation.py``), when SfM failed; with the
    dataset's intrinsics, else the user's field of view (``ingest.casual.fov_deg``), else a default."""
    train, hint = scene.splits["train"], scene.fov_hint_deg
    known_K = None if train.intrinsics is None else store.get_array(train.intrinsics)
    fov_entry = {}
    if known_K is None and hint is not None:
        known_K = pinhole_from_fov(hint, train.width, train.height, len(rgb))
        fov_entry = {"intrinsics": f"ingest.casual.fov_deg = {hint:g}"}
    features = sift_features(rgb)
    result = rotation_only_poses(rgb, known_K, scene.source.name, features=features)
    rotations = result.cam_from_world[:, :3, :3]
    span_deg = float(rotation_angles_deg(rotations, np.broadcast_to(rotations[0], rotations.shape)).max())
    if span_deg < cfg.static_camera_deg:
        raise StageError(f"scene {scene.source.name}: the camera does not move (structure from motion found no "
                         f"parallax and the views turn by {span_deg:.2f} deg at most over {len(rgb)} frames): "
                         "nothing beyond the first view can be reconstructed; a static camera needs the scene's "
                         "depth and poses (DyCheck, Kubric-4D)")
    parallax = clip_parallax(features, max(train.width, train.height))
    _refuse_parallax(parallax, cfg, why)
    log.warning("%s; falling back to a camera that only rotates (parallax %s)", why, parallax.describe())
    depth = np.ones(rgb.shape[:3], np.float32)
    updates = {
        "cam_from_world": store.put_array(result.cam_from_world, "cam_from_world float64 [N, 4, 4], OpenCV, "
                                                                 "rotation only (centres at the origin)"),
        "intrinsics": store.put_array(result.intrinsics, "K float64 [N, 3, 3], pixel centres at 0"),
        "depth_m": store.put_array(depth, "z-depth float32 [N, H, W], constant 1 scene unit (rotation only)"),
    }
    estimated = {**scene.estimated, "poses": f"rotation-only fallback ({why.split(': ', 1)[-1].split(';')[0]}; "
                                             f"parallax {parallax.describe()}; "
                                             f"median homography inliers {np.median(result.inlier_fractions):.0%}, "
                                             f"{result.num_held} pairs held)",
                 "depth": "constant (rotation only)", **fov_entry}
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
    refuse_impossible(scene, cfg)
    train = scene.splits["train"]
    rgb = np.asarray(store.get_array(train.rgb, mmap=True))
    est = Estimates(estimated=dict(scene.estimated), metric=scene.metric_scale)
    result = None
    if poses_wanted(scene, cfg):
        moving = None if train.dynamic_mask is None else np.asarray(store.get_array(train.dynamic_mask, mmap=True))
        try:
            result = resolve_poses(scene, cfg, store, rgb, moving, est)
        except RegistrationError as exc:
            if not cfg.rotation_fallback or train.depth_m is not None or cfg.depth == "learned":
                raise  # the fallback's constant depth would silently replace what was asked for
            return _rotation_only(scene.model_copy(update={"estimated": est.estimated}), cfg, store, rgb,
                                  str(exc), progress)
    resolve_depth(scene, cfg, store, rgb, held, progress, est)
    masks = resolve_masks(scene, cfg, store, rgb, progress, est)
    if result is not None and masks is not None:
        est = _masks_in_the_loop(scene, cfg, store, rgb, held, progress, est, result, masks)
    if not est.updates:
        return scene
    updates = est.updates
    stats = scene.stats
    if "dynamic_mask" in updates:
        stats = stats.model_copy(update={"dynamic_fraction": float(store.get_array(updates["dynamic_mask"]).mean())})
    if "depth_m" in updates:
        stats = stats.model_copy(update={"depth_valid_fraction": 1.0})
    out = scene.model_copy(update={"splits": {**scene.splits, "train": _replace(train, **updates)},
                                   "estimated": est.estimated, "metric_scale": est.metric, "stats": stats,
                                   **est.poses_from})
    geometry_estimated = "cam_from_world" in updates or "depth_m" in updates
    return _checked(out, cfg, store) if cfg.self_check and geometry_estimated else out


def _masks_in_the_loop(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, rgb: np.ndarray,
                       held: frozenset[int], progress: Progress | None, est: Estimates, result: PoseResult,
                       masks: np.ndarray) -> Estimates:
    """Cameras, depth and masks again, with SfM's features kept off the last round's moving regions, until
    the masks and the registered frames stop changing or ``cfg.mask_rounds`` is reached. A round whose SfM
    fails keeps the previous one."""
    rounds = 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * cfg.mask_sfm_margin_px + 1,) * 2)
    while rounds < cfg.mask_rounds:
        moving = np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in masks])
        trial = est.copy()
        try:
            again = resolve_poses(scene, cfg, store, rgb, moving, trial)
        except RegistrationError as exc:
            log.warning("scene %s: SfM with the moving regions masked failed (%s); keeping round %d",
                        scene.source.name, exc, rounds)
            break
        resolve_depth(scene, cfg, store, rgb, held, progress, trial)
        new = resolve_masks(scene, cfg, store, rgb, progress, trial)
        rounds += 1
        est = trial
        same_frames = np.array_equal(again.registered, result.registered)
        agreement = iou(new, masks)
        log.info("scene %s: round %d of cameras, depth and masks: %d/%d registered, masks IoU %.3f with the "
                 "previous round", scene.source.name, rounds, again.num_registered, len(rgb), agreement)
        result, masks = again, new
        if same_frames and agreement >= cfg.mask_rounds_stop_iou:
            break
    if rounds > 1:
        est.estimated["poses"] += f"; SfM features off the moving regions of round {rounds - 1}"
        est.estimated["dynamic_mask"] += f" ({rounds} rounds with SfM)"
    return est
