"""One resolver per quantity the estimate stage completes: the cameras, the depth, the dynamic masks.

Each reads what the dataset has and the config asks for, estimates what is missing, and records it in an
``Estimates``: store references by ``SplitArtifact`` field, and the manifest's ``estimated`` entries. The
stage (``stage.py``) runs them in order, repeats them while the masks improve the cameras, and assembles the
scene.
"""

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pastel_core.artifacts.models import FocalVerdict, SceneArtifact
from pastel_core.errors import StageError, naming_scene
from pastel_core.estimate.config import EstimateConfig
from pastel_core.estimate.depth import multiview_depth
from pastel_core.estimate.flow import make_flow
from pastel_core.estimate.focal import (
    judge_focal,
    no_fallback_error,
    pinhole_from_fov,
    plausible_focal,
    subset_focals,
)
from pastel_core.estimate.learned_depth import LearnedDepth, align_video, metric_scale
from pastel_core.estimate.mask_tracks import pool_along_tracks
from pastel_core.estimate.masks import dynamic_masks
from pastel_core.estimate.poses import PoseResult, estimate_poses
from pastel_core.fileio.store import ArtifactStore
from pastel_core.stages import Progress

log = logging.getLogger(__name__)


@dataclass
class Estimates:
    """What the stage has estimated so far for the training split."""

    estimated: dict[str, str]  # the manifest's entries: quantity -> how it was obtained
    metric: bool  # the scene's units are metres
    updates: dict[str, object] = field(default_factory=dict)  # SplitArtifact field -> new store reference
    sparse: list[tuple[np.ndarray, np.ndarray]] | None = None  # SfM points per frame (uv, depth)
    poses_from: dict[str, object] = field(default_factory=dict)  # SceneArtifact fields describing the poses
    swept: bool = False  # the depth is a plane sweep's: wrong on moving objects, its segments leak

    def copy(self) -> "Estimates":
        return dataclasses.replace(self, estimated=dict(self.estimated), updates=dict(self.updates),
                                   poses_from=dict(self.poses_from))

    def ref(self, scene: SceneArtifact, key: str):
        """The training split's ``key`` as it stands: estimated, else the dataset's."""
        return self.updates.get(key, getattr(scene.splits["train"], key))


def refuse_impossible(scene: SceneArtifact, cfg: EstimateConfig) -> None:
    """What the config demands and the dataset lacks, refused before any work."""
    train, name = scene.splits["train"], scene.source.name
    if cfg.poses == "dataset" and (train.cam_from_world is None or train.intrinsics is None):
        raise StageError(f"scene {name}: estimate.poses='dataset' but the dataset has no camera poses; use 'auto' "
                         "or 'colmap'")
    if cfg.dynamic_mask == "dataset" and train.dynamic_mask is None:
        raise StageError(f"scene {name}: estimate.dynamic_mask='dataset' but the dataset has none")
    if cfg.depth == "dataset" and train.depth_m is None:
        raise StageError(f"scene {name}: estimate.depth='dataset' but the dataset has no training depth; use "
                         "'auto' or 'planesweep'")


def poses_wanted(scene: SceneArtifact, cfg: EstimateConfig) -> bool:
    train = scene.splits["train"]
    return cfg.poses == "colmap" or (cfg.poses == "auto" and (train.cam_from_world is None or train.intrinsics is None))


def masks_wanted(scene: SceneArtifact, cfg: EstimateConfig) -> bool:
    return cfg.dynamic_mask == "flow" or (cfg.dynamic_mask == "auto" and scene.splits["train"].dynamic_mask is None)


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


def resolve_poses(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, rgb: np.ndarray,
                  moving: np.ndarray | None, est: Estimates) -> PoseResult:
    """Cameras by SfM (features kept off ``moving``), the focal length checked, the scale fixed from the
    dataset's depth or normalised to a median sparse depth of 1. A ``RegistrationError`` when SfM registers
    too few frames, a ``StageError`` for an implausible focal length with no field of view to fall back to."""
    train, name = scene.splits["train"], scene.source.name
    known_K = None if train.intrinsics is None else store.get_array(train.intrinsics)
    verdict = None
    estimated = est.estimated
    result = estimate_poses(rgb, known_K, cfg.colmap, name, moving)
    if known_K is None and cfg.focal_check.enabled:
        result, verdict, known_K = _confirm_focal(scene, cfg, rgb, moving, result, estimated)
    if verdict is not None and not verdict.confident and known_K is None:
        if not verdict.plausible:
            raise no_fallback_error(name, verdict)
        log.warning("scene %s: the self-calibrated focal length %.1f px is not confirmed: %s; give "
                    "ingest.casual.fov_deg to fall back to the camera's field of view", name, verdict.focal_px,
                    verdict.reason)
    sparse = result.sparse
    est.poses_from = {"poses_method": "colmap", "registered_fraction": result.num_registered / len(rgb),
                      "focal_check": verdict}
    est.updates["intrinsics"] = store.put_array(result.intrinsics, "K float64 [N, 3, 3], pixel centres at 0")
    pnp = f", {result.num_pnp} of them by PnP between keyframes" if result.num_pnp else ""
    estimated["poses"] = (f"colmap ({result.num_registered}/{len(rgb)} registered{pnp}, {result.num_points} "
                          f"points, {result.reprojection_px:.2f} px)")
    if known_K is None:
        estimated["intrinsics"] = "colmap" if verdict is None else (
            f"colmap ({'confident' if verdict.confident else 'not confirmed'}: {verdict.reason})")
    est.metric = False
    if train.depth_m is None:
        # no metric depth: normalise the arbitrary SfM scale to a median sparse depth of 1 scene unit, so
        # scale-dependent defaults downstream see a scene of the usual size whatever COLMAP picked
        unit = result.median_sparse_depth()
        est.updates["cam_from_world"] = store.put_array(result.scaled(1.0 / unit), "cam_from_world float64 "
                                                        "[N, 4, 4], OpenCV, SfM units (median sparse depth 1)")
        est.sparse = [(uv, z / unit) for uv, z in sparse]
    else:
        # the dataset's depth fixes the SfM scale (metric when it is): median ratio over the sparse points
        scale = result.metric_scale_from(store.get_array(train.depth_m, mmap=True))
        est.updates["cam_from_world"] = store.put_array(result.scaled(scale), "cam_from_world float64 [N, 4, 4], "
                                                        "OpenCV, the dataset's depth units (SfM scaled to it)")
        est.metric = scene.metric_scale
        est.sparse = [(uv, z * scale) for uv, z in sparse]
        estimated["poses"] += f", scaled x{scale:.4g} to the dataset's depth"
    return result


def resolve_depth(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, rgb: np.ndarray,
                  held: frozenset[int], progress: Progress | None, est: Estimates) -> None:
    """Training depth: the dataset's, a learned model's aligned to the SfM points, or a plane sweep."""
    name = scene.source.name
    if cfg.depth == "learned":
        if est.sparse is None:
            raise StageError(f"scene {name}: learned depth is aligned to the SfM points, and the poses came from "
                             "the dataset; set estimate.poses='colmap'")
        model = LearnedDepth(cfg.depth_model_dir)
        predictions = [model(np.asarray(rgb[i])) for i in range(len(rgb))]
        if model.kind == "metric":
            factor = float(np.median([metric_scale(p, uv, z) for p, (uv, z) in zip(predictions, est.sparse,
                                                                                   strict=True) if (z > 0).any()]))
            poses = store.get_array(est.ref(scene, "cam_from_world")).copy()
            poses[:, :3, 3] *= factor
            est.updates["cam_from_world"] = store.put_array(poses, "cam_from_world float64 [N, 4, 4], OpenCV, "
                                                                   "metres (SfM scaled to the learned metric depth)")
            depth, est.metric = np.stack(predictions), True
        else:
            depth = align_video(predictions, est.sparse)
        unit = "metres" if est.metric else "SfM scene units"
        est.updates["depth_m"] = store.put_array(depth.astype(np.float32), f"z-depth float32 [N, H, W], {unit}, "
                                                                           "learned")
        est.estimated["depth"] = f"learned ({Path(cfg.depth_model_dir).name}, {model.kind}, aligned to SfM)"
    elif cfg.depth == "planesweep" or (cfg.depth == "auto" and scene.splits["train"].depth_m is None):
        near_far = (scene.near_m, scene.far_m) if scene.near_m and scene.far_m else None
        if est.sparse is None and near_far is None:
            raise StageError(f"scene {name}: plane-sweep depth needs the SfM points or the dataset's near/far "
                             "bounds, and it has neither; set estimate.poses='colmap'")
        with naming_scene(name):
            depth, confident = multiview_depth(rgb, store.get_array(est.ref(scene, "intrinsics")),
                                               store.get_array(est.ref(scene, "cam_from_world")), est.sparse,
                                               cfg.planesweep, progress, near_far=near_far, excluded=held)
        unit = "metres" if est.metric else "SfM scene units"
        est.updates["depth_m"] = store.put_array(depth, f"z-depth float32 [N, H, W], {unit}, plane sweep")
        est.estimated["depth"] = f"planesweep ({confident.mean():.0%} confident, rest filled)"
        est.swept = True


def resolve_masks(scene: SceneArtifact, cfg: EstimateConfig, store: ArtifactStore, rgb: np.ndarray,
                  progress: Progress | None, est: Estimates) -> np.ndarray | None:
    """Dynamic masks from flow against the cameras and depth (``masks.py``) when wanted; None otherwise."""
    if not masks_wanted(scene, cfg):
        return None
    estimated_depth = "depth_m" in est.updates
    flow = make_flow(cfg.flow, cfg.weights_dir)
    masks = dynamic_masks(rgb, np.asarray(store.get_array(est.ref(scene, "depth_m"), mmap=True)),
                          store.get_array(est.ref(scene, "intrinsics")),
                          store.get_array(est.ref(scene, "cam_from_world")), flow,
                          gaps=cfg.mask_gaps, tau_px=cfg.mask_tau_px, tau_rel=cfg.mask_tau_rel,
                          depth_tolerance=cfg.mask_estimated_depth_tolerance if estimated_depth
                          else cfg.mask_depth_tolerance,
                          segment_fraction=0.0 if est.swept else cfg.mask_segment_fraction, progress=progress)
    how = f"flow '{cfg.flow}' vs camera motion"
    pooled = estimated_depth and cfg.mask_track_window > 0
    if pooled:
        # estimated depth hides the motion along the epipolar lines: carry each point's evidence along its track
        masks = pool_along_tracks(masks, rgb, flow, cfg.mask_track_window, cfg.mask_track_fraction,
                                  colour_scale=cfg.mask_colour_segment_scale)
        how += f", pooled along tracks of {cfg.mask_track_window} frames each way"
    est.updates["dynamic_mask"] = store.put_array(masks, f"dynamic mask bool [N, H, W], True = moving object ({how})")
    est.estimated["dynamic_mask"] = f"flow-{cfg.flow}" + (", along tracks" if pooled else "")
    return masks
