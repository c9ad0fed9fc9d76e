"""Stage 6a, ``fit``: the 4D Gaussian scene initialised from the training
frames and the merged static cloud (``gaussians/init.py``) and fitted to the
frames (``loop.py``)."""

import time

import numpy as np

from pastel_core.artifacts.expand import StaticCloudArtifact
from pastel_core.artifacts.gaussians import FitStats, GaussianSceneArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.expand.cloud import load_static_cloud
from pastel_core.expand.stage import load_frames
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fit.config import FitConfig
from pastel_core.fit.loop import FitLog, LoopOptions, optimise, scene_extent
from pastel_core.fit.views import TrainingViews, save_log, train_psnr
from pastel_core.gaussians.checkpoint import save_checkpoint
from pastel_core.gaussians.init import init_scene
from pastel_core.gaussians.model import resolve_device
from pastel_core.stages import Progress

__all__ = ["FitConfig", "fit_stage"]


def fit_stage(scene: SceneArtifact, cloud: StaticCloudArtifact, cfg: FitConfig, store: ArtifactStore,
              progress: Progress | None = None) -> GaussianSceneArtifact:
    """The 4D Gaussian scene initialised from the expand stage's merged static cloud and the frames' moving
    points, fitted to the input frames."""
    frames = load_frames(scene, store)
    static = load_static_cloud(cloud, store)
    device = resolve_device(cfg.device)
    model = init_scene(frames, static, cfg.num_bases, cfg.max_dynamic_init, cfg.init_opacity, cfg.seed,
                       max_gaussians=cfg.max_gaussians).to(device)
    views = TrainingViews(scene, store, device)
    initial = train_psnr(model, views)
    log = FitLog()
    start = time.perf_counter()
    loop = LoopOptions(steps=cfg.steps, width=views.split.width, height=views.split.height,
                       extent=scene_extent(model, views.cams), densify=True)
    optimise(model, views, cfg, loop, num_views=len(views), log=log, progress=progress)
    seconds = time.perf_counter() - start
    losses, figure = save_log(log, store, "fit")
    stats = FitStats(steps=cfg.steps, seconds=seconds, steps_per_second=cfg.steps / max(seconds, 1e-9),
                     num_static=len(model.static), num_dynamic=len(model.dynamic), num_bases=model.bases.num_bases,
                     canonical_t=model.bases.canonical_t, initial_train_psnr=initial,
                     final_train_psnr=train_psnr(model, views),
                     final_losses={k: float(np.mean(v[-20:])) for k, v in log.losses.items()},
                     densify_events=tuple(log.events))
    return GaussianSceneArtifact(checkpoint=save_checkpoint(model, store, "4D Gaussian scene (fit)"), losses=losses,
                                 figures={"loss_curve": figure}, stats=stats)
