"""Stage 6c, ``render``: the 4D scene's outputs.

* The evaluation views (val, the synthetic ``beyond`` views, the held-out
  input frames of the holdout protocol) rendered at
  their times, by the fitted scene and by the refined one, in the layout the
  evaluator reads (uint8 [N, H, W, 3], split order); a view at a training
  frame's time is rendered at that frame, one between two training frames (a
  held-out frame) with the motion interpolated between them, any other at
  the nearest training frame. The refined scene's views are stored twice:
  alone (``refined``: black where no Gaussian covers a pixel, as the paper
  renders, so what is compared with its tables) and over the inpainted
  panorama (``refined_background``, ``background.py``; not rendered with
  ``panorama_background=False``). Both come from one rasterization.
* Every trajectory rendered to an MP4, for people to watch.
* Rendering speed (evaluation views, no gradients).
* Exports: the scene at its canonical frame (and at chosen frames) as the
  standard 3DGS PLY, and the whole dynamic scene (canonical Gaussians, motion
  bases and coefficients) as an NPZ.
"""

import time

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.gaussians import BACKGROUND_KEY, GaussianSceneArtifact, RenderArtifact
from pastel_core.artifacts.models import ArtifactRef, MediaType, SceneArtifact, SplitArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.fileio.splat_ply import write_splat_ply
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fileio.video import write_mp4
from pastel_core.gaussians.background import PanoramaBackground
from pastel_core.gaussians.checkpoint import load_checkpoint, save_checkpoint
from pastel_core.gaussians.model import DeviceName, GaussianScene, resolve_device


class RenderConfig(BaseModel):
    """Renders and exports of the 4D scene."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    splits: tuple[str, ...] = Field(("val", "beyond", "holdout"),
                                    description="Evaluation splits to render, where present.")
    export_frames: tuple[int, ...] = Field((), description="Training frames to export as 3DGS PLY "
                                                           "(OUT/exports/frames/<t>.ply), besides the canonical one.")
    export_every: int = Field(0, ge=0, description="Also export every n-th training frame as a 3DGS PLY "
                                                   "(0: none; 1: every frame).")
    video_fps: float = Field(10.0, gt=0, description="Frame rate of the trajectory MP4s.")
    device: DeviceName = Field("auto", description="auto (CUDA when available) | cpu | cuda[:N].")
    panorama_background: bool = Field(True, description="Show the inpainted panorama where no Gaussian covers a "
                                                        "pixel (background.py); False: black.")


def _uint8(rgb: torch.Tensor) -> np.ndarray:
    return np.round(rgb.detach().clamp(0, 1).cpu().numpy() * 255).astype(np.uint8)


def render_views(model: GaussianScene, t: int | float, cam_from_world: torch.Tensor, K: torch.Tensor, width: int,
                 height: int, background: PanoramaBackground | None) -> tuple[np.ndarray, np.ndarray | None]:
    """uint8 [H, W, 3] of one view alone, and over the panorama background when one is given (else None)."""
    out = model.render(t, cam_from_world[None], K[None], width, height)
    alone = _uint8(out.rgb[0])
    if background is None:
        return alone, None
    over = out.rgb[0] + (1.0 - out.alpha[0])[..., None] * background.image(cam_from_world, K, width, height)
    return alone, _uint8(over)


def render_view(model: GaussianScene, t: int | float, cam_from_world: torch.Tensor, K: torch.Tensor, width: int,
                height: int, background: PanoramaBackground | None) -> np.ndarray:
    """uint8 [H, W, 3] of one view, over the panorama background when one is given."""
    alone, over = render_views(model, t, cam_from_world, K, width, height, background)
    return alone if over is None else over


def render_split(model: GaussianScene, split: SplitArtifact, train: SplitArtifact, store: ArtifactStore,
                 background: PanoramaBackground | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """A split's views alone and over ``background`` (None when no background is given), uint8 [N, H, W, 3]."""
    device = model.static.means.device
    cams = torch.from_numpy(store.get_array(split.cam_from_world)).float().to(device)
    Ks = torch.from_numpy(store.get_array(split.intrinsics)).float().to(device)
    alone = np.zeros((split.num_frames, split.height, split.width, 3), np.uint8)
    over = None if background is None else np.zeros_like(alone)
    with torch.no_grad():
        for i, t in enumerate(split.time_ids):
            a, o = render_views(model, train.frame_position(t), cams[i], Ks[i], split.width, split.height,
                                background)
            alone[i] = a
            if over is not None:
                over[i] = o
    return alone, over


def splat_ply_at(model: GaussianScene, t: int, store: ArtifactStore, meaning: str) -> ArtifactRef:
    with torch.no_grad():
        g = model.at_time(t)
        means, quats, scales, opacities, colors = (x.cpu().numpy() for x in (g.means, g.quats, g.scales,
                                                                             g.opacities, g.colors))
        arrays = (means, quats, np.log(scales), np.log(opacities) - np.log1p(-opacities), colors)
    return store.put_file(MediaType.PLY, lambda p: write_splat_ply(p, *arrays), meaning)


def export_frame_indices(cfg: RenderConfig, num_frames: int) -> list[int]:
    """The frames exported as 3DGS PLY: ``export_frames`` and every ``export_every``-th, within the scene."""
    every = set(range(0, num_frames, cfg.export_every)) if cfg.export_every else set()
    return sorted(t for t in set(cfg.export_frames) | every if 0 <= t < num_frames)


def render_stage(scene: SceneArtifact, fitted: GaussianSceneArtifact, refined: GaussianSceneArtifact,
                 plan: TrajectoryArtifact, panorama: PanoramaArtifact, cfg: RenderConfig,
                 store: ArtifactStore) -> RenderArtifact:
    start = time.perf_counter()
    background = PanoramaBackground.from_panorama(panorama, store) if cfg.panorama_background else None
    train = scene.splits["train"]
    device = resolve_device(cfg.device)
    models = {"fit": load_checkpoint(fitted.checkpoint, store).to(device),
              "refined": load_checkpoint(refined.checkpoint, store).to(device)}
    predictions: dict[str, dict[str, ArtifactRef]] = {}
    rendered, render_seconds = 0, 0.0
    for method, model in models.items():
        predictions[method] = {}
        for name in cfg.splits:
            split = scene.splits.get(name)
            if split is None or name == "train":
                continue
            t0 = time.perf_counter()
            # The fitted scene is a baseline compared with the paper's way of rendering: alone only.
            alone, over = render_split(model, split, train, store, background if method == "refined" else None)
            if method == "refined":
                render_seconds += time.perf_counter() - t0
                rendered += len(alone)
            predictions[method][name] = store.put_array(alone, f"{method} renders of {name} uint8 [N, H, W, 3]")
            if over is not None:
                predictions.setdefault(BACKGROUND_KEY, {})[name] = store.put_array(
                    over, f"refined renders of {name} over the panorama background uint8 [N, H, W, 3]")
    final = models["refined"]
    videos = []
    with torch.no_grad():
        for record in plan.trajectories:
            cams = torch.from_numpy(store.get_array(record.cam_from_world)).float().to(device)
            Ks = torch.from_numpy(store.get_array(record.intrinsics)).float().to(device)
            frames = np.stack([render_view(final, t, cams[i], Ks[i], record.width_px, record.height_px, background)
                               for i, t in enumerate(record.source_frames)])
            videos.append(store.put_file(MediaType.MP4, lambda p, v=frames: write_mp4(p, v, cfg.video_fps),
                                         f"trajectory {record.index} rendered"))
    canonical = final.bases.canonical_t
    frame_plys = {str(t): splat_ply_at(final, t, store, f"3DGS PLY at frame {t}")
                  for t in export_frame_indices(cfg, final.num_frames)}
    stored = None if background is None else store.put_array(background.uint8(), "render background uint8 [h, w, 3]")
    return RenderArtifact(predictions=predictions, trajectory_videos=tuple(videos), background=stored,
                          splat_ply=splat_ply_at(final, canonical, store, f"3DGS PLY at canonical frame {canonical}"),
                          motion=save_checkpoint(final, store, "4D Gaussian scene (canonical + motion)"),
                          frame_plys=frame_plys, render_fps=rendered / max(render_seconds, 1e-9),
                          seconds=time.perf_counter() - start)
