"""Stage 6b, ``refine``: strategic supervision (paper, Sec. 3.3).

For every trajectory view (step l of trajectory m, at the time of its source
frame):

* invisible mask: the pixels the warp left empty (the paper's -1);
* unreliable mask: the pixels where the SSIM map between the current render
  (the fitted scene, before refinement) and the warped image is below
  ``epsilon`` = 0.3 (kornia's per-pixel SSIM map, mean over RGB);
* ``M_refine = invisible | unreliable``.

Training then continues on both: input frames with the fit's losses, and
trajectory views with ``L_refine = L_rgb(M_refine * render, M_refine *
refined)``, the refined prior video as the target, so the prior only ever
supervises invisible or unreliable pixels. ``strategic=False`` is the
ablation in which the prior supervises every pixel. Every ``prior_every``-th
step is a trajectory view (the others are input frames).
"""

import time

import kornia
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.gaussians import FitStats, GaussianSceneArtifact, RefineStats
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.fileio.store import ArtifactStore
from pastel_core.gaussians.fit import FitConfig, FitLog, View, optimise, scene_extent
from pastel_core.gaussians.model import GaussianScene
from pastel_core.gaussians.stage import Progress, TrainingViews, load_scene, save_log, save_scene, train_psnr


class RefineConfig(BaseModel):
    """Strategic supervision of the 4D Gaussians by the refined prior videos."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    steps: int = Field(300, ge=0, description="Refinement steps (input frames and trajectory views together).")
    strategic: bool = Field(True, description="False: the prior supervises every pixel (the ablation).")
    unreliable_ssim: float = Field(0.3, ge=-1, le=1, description="epsilon: SSIM below this is unreliable.")
    prior_weight: float = Field(1.0, ge=0, description="Weight of L_refine against the input-frame losses.")
    prior_every: int = Field(2, ge=1, description="Every n-th step is a trajectory view.")
    seed: int = Field(1, description="Seed of the view order.")


def refine_masks(model: GaussianScene, cams: np.ndarray, Ks: np.ndarray, times: tuple[int, ...], warped: np.ndarray,
                 valid: np.ndarray, epsilon: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(invisible, unreliable) bool [L, H, W] of one trajectory from the current render."""
    unreliable = np.zeros(valid.shape, bool)
    with torch.no_grad():
        for i, t in enumerate(times):
            out = model.render(t, torch.from_numpy(cams[i][None]).float(), torch.from_numpy(Ks[i][None]).float(),
                               width, height)
            render = out.rgb[0].clamp(0, 1).permute(2, 0, 1)[None]
            target = torch.from_numpy(warped[i]).float().permute(2, 0, 1)[None] / 255.0
            ssim_map = kornia.metrics.ssim(render, target, 11)[0].mean(0)
            unreliable[i] = (ssim_map < epsilon).numpy()
    return ~valid, unreliable


def refine_stage(scene: SceneArtifact, fitted: GaussianSceneArtifact, plan: TrajectoryArtifact,
                 expanded: ExpandArtifact, refined: PriorArtifact, fit_cfg: FitConfig, cfg: RefineConfig,
                 store: ArtifactStore, progress: Progress | None = None) -> GaussianSceneArtifact:
    model = load_scene(fitted.checkpoint, store)
    train = TrainingViews(scene, store)
    prior_views: list[View] = []
    invisible_px = unreliable_px = union_px = total_px = 0
    width = height = 0
    for record, warped, video in zip(plan.trajectories, expanded.trajectories, refined.trajectories, strict=True):
        width, height = record.width_px, record.height_px
        cams, Ks = store.get_array(record.cam_from_world), store.get_array(record.intrinsics)
        rgb, valid = store.get_array(warped.rgb), store.get_array(warped.valid)
        invisible, unreliable = refine_masks(model, cams, Ks, record.source_frames, rgb, valid, cfg.unreliable_ssim,
                                             width, height)
        mask = invisible | unreliable if cfg.strategic else np.ones_like(valid)
        invisible_px, unreliable_px = invisible_px + int(invisible.sum()), unreliable_px + int(unreliable.sum())
        union_px, total_px = union_px + int(mask.sum()), total_px + mask.size
        target = store.get_array(video.rgb)
        for i, t in enumerate(record.source_frames):
            prior_views.append(View(t=t, cam_from_world=torch.from_numpy(cams[i]).float(),
                                    K=torch.from_numpy(Ks[i]).float(),
                                    rgb=torch.from_numpy(target[i]).float() / 255.0,
                                    rgb_mask=torch.from_numpy(mask[i]), rgb_weight=cfg.prior_weight))
    if (width, height) != (train.split.width, train.split.height) and prior_views:
        raise ValueError(f"trajectory views are {width}x{height} but the input frames "
                         f"{train.split.width}x{train.split.height}")
    num_train = len(train)
    gen = torch.Generator().manual_seed(cfg.seed)

    def sampler(step: int) -> int:
        if prior_views and step % cfg.prior_every == cfg.prior_every - 1:
            return num_train + int(torch.randint(len(prior_views), (1,), generator=gen))
        return int(torch.randint(num_train, (1,), generator=gen))

    views = lambda i: train(i) if i < num_train else prior_views[i - num_train]  # noqa: E731
    log = FitLog()
    start = time.perf_counter()
    initial = train_psnr(model, train)
    optimise(model, views, num_train + len(prior_views), fit_cfg, train.split.width, train.split.height, cfg.steps,
             scene_extent(model, train.cams), False, log, progress, sampler=sampler)
    seconds = time.perf_counter() - start
    losses, figure = save_log(log, store, "refine")
    fit_stats = FitStats(
        steps=cfg.steps, seconds=seconds, steps_per_second=cfg.steps / max(seconds, 1e-9),
        num_static=len(model.static), num_dynamic=len(model.dynamic), num_bases=model.bases.num_bases,
        canonical_t=model.bases.canonical_t, initial_train_psnr=initial, final_train_psnr=train_psnr(model, train),
        final_losses={k: float(np.mean(v[-20:])) for k, v in log.losses.items()}, densify_events=())
    refine_stats = RefineStats(strategic=cfg.strategic, num_prior_views=len(prior_views),
                               invisible_fraction=invisible_px / max(total_px, 1),
                               unreliable_fraction=unreliable_px / max(total_px, 1),
                               supervised_fraction=union_px / max(total_px, 1))
    return GaussianSceneArtifact(checkpoint=save_scene(model, store, "4D Gaussian scene (refined)"), losses=losses,
                                 figures={"loss_curve": figure}, stats=fit_stats, refine=refine_stats)
