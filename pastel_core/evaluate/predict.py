"""Predictions for evaluation views, from what the pipeline has so far: the
view expansion's warp (the merged static cloud plus the moving points of the
training frame at the same time) filled by the generative prior, each static
evaluation camera's frames forming one video for the prior.

When the 4D scene renders, its renders replace these; until then this is the
method the evaluation scores ("warp + <prior backend>").
"""

from dataclasses import dataclass

import numpy as np
import torch

from pastel_core.artifacts.models import SceneArtifact, SplitArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.expand.points import Frames, moving_points
from pastel_core.expand.stage import ExpandConfig, load_frames, splat_view, static_cloud
from pastel_core.expand.warp import SplatPoints, paper_video
from pastel_core.fileio.store import ArtifactStore
from pastel_core.prior.base import PriorInputs, ViewGeometry, make_prior
from pastel_core.prior.stage import PriorConfig, panorama_lookup


@dataclass(frozen=True)
class WarpedSplit:
    rgb: np.ndarray  # uint8 [N, H, W, 3], 0 where invalid
    valid: np.ndarray  # bool [N, H, W]


def warp_split(split: SplitArtifact, train: SplitArtifact, frames: Frames, static: SplatPoints,
               cfg: ExpandConfig, store: ArtifactStore) -> WarpedSplit:
    """Each evaluation frame warped from the static cloud and the moving points at its time."""
    cams, Ks = store.get_array(split.cam_from_world), store.get_array(split.intrinsics)
    rgb = np.zeros((split.num_frames, split.height, split.width, 3), np.uint8)
    valid = np.zeros((split.num_frames, split.height, split.width), bool)
    cached = None  # frames are often sorted by time: keep the last moving points
    for i, t in enumerate(split.time_ids):
        source = train.nearest_frame(t)
        if cached is None or cached[0] != source:
            cached = (source, moving_points(frames, source, static_too=not cfg.merge_static))
        points = SplatPoints.concat([static, cached[1]]) if cfg.merge_static else cached[1]
        view = splat_view(points, torch.from_numpy(cams[i]),
                          torch.from_numpy(Ks[i]), split.width, split.height, cfg)
        rgb[i], valid[i] = view.rgb.numpy(), view.valid.numpy()
    return WarpedSplit(rgb, valid)


def refine_split(warped: WarpedSplit, split: SplitArtifact, scene: SceneArtifact, panorama: PanoramaArtifact,
                 cfg: PriorConfig, store: ArtifactStore) -> np.ndarray:
    """The prior's fill of every evaluation camera's video, uint8 [N, H, W, 3]."""
    prior = make_prior(cfg.backend, **cfg.backend_options())
    lookup = panorama_lookup(panorama, store) if cfg.backend == "panorama" else None
    train_rgb = store.get_array(scene.splits["train"].rgb, mmap=True)
    reference = np.asarray(train_rgb[: cfg.num_reference], np.float32) / 255.0
    cams, Ks = store.get_array(split.cam_from_world), store.get_array(split.intrinsics)
    out = np.zeros_like(warped.rgb)
    for cam_id in sorted(set(split.camera_ids)):
        sel = [i for i, c in enumerate(split.camera_ids) if c == cam_id]
        inputs = PriorInputs(paper_video(warped.rgb[sel], warped.valid[sel]), warped.valid[sel], reference,
                             cfg.prompt, ViewGeometry(cams[sel], Ks[sel], lookup))
        out[sel] = np.round(np.clip(prior.refine(inputs), 0, 1) * 255).astype(np.uint8)
    return out


def predict_splits(scene: SceneArtifact, panorama: PanoramaArtifact, names: tuple[str, ...], expand: ExpandConfig,
                   prior: PriorConfig, store: ArtifactStore) -> dict[str, tuple[WarpedSplit, np.ndarray]]:
    """(warped, refined) for each named split the scene has."""
    names = tuple(n for n in names if n in scene.splits and n != "train")
    if not names:
        return {}
    frames = load_frames(scene, store)
    static, _ = static_cloud(frames, expand)
    out = {}
    for name in names:
        warped = warp_split(scene.splits[name], scene.splits["train"], frames, static, expand, store)
        out[name] = (warped, refine_split(warped, scene.splits[name], scene, panorama, prior, store))
    return out
