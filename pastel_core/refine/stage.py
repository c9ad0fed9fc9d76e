"""Stage 6b, ``refine``: strategic supervision (paper, Sec. 3.3).

For every trajectory view (step l of trajectory m, at the time of its source
frame):

* invisible mask: the pixels the warp left empty (the paper's -1);
* unreliable mask: the pixels where the SSIM map between the current render
  (the fitted scene, before refinement) and the warped image is below
  ``epsilon`` = 0.3 (kornia's per-pixel SSIM map, mean over RGB);
* ``M_refine = invisible | unreliable``.

Training then continues on both: input frames with the fit's losses, and
trajectory views with ``L_refine = L_rgb(M_refine * render, M_refine * V')``,
the prior's filled video V' (the paper's refined video) as the target, so
the prior only ever supervises invisible or unreliable pixels. ``strategic=False`` is the
ablation in which the prior supervises every pixel. Every ``prior_every``-th
step is a trajectory view (the others are input frames).

Seeding: where the warp is blind there are no Gaussians to supervise, so
before training, static Gaussians are added at the invisible pixels of every
``seed_every``-th trajectory step (on a ``seed_stride`` grid), coloured by the
prior's filled video and placed at the far depth of the hole's border (a
disocclusion's hidden surface lies behind the occluder); at most
``max_seed_gaussians``, a fixed-seed subset. Seeds stand for what no input
frame saw, so those an input frame sees are culled (``cull_seen_seeds``):
first those that project into its image in front of the fitted scene's
depth there, then those that still paint it through a thin surface
(``guard.py``). Uncut, the seeds lowered the demo's covisible val PSNR by
3.9 dB before any step, and training left 0.3 dB of it.

The covisible guard (``guard.py``): on a trajectory view, the gradients of
the Gaussians an input frame paints are dropped, so the prior only shapes
the seeds and what every input frame hides.
"""

import time

import cv2
import kornia
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.gaussians import FitStats, GaussianSceneArtifact, RefineStats
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.errors import StageError
from pastel_core.expand.warp import SplatPoints
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fit.config import FitConfig
from pastel_core.fit.loop import FitLog, LoopOptions, View, optimise, scene_extent
from pastel_core.fit.views import TrainingViews, save_log, train_psnr
from pastel_core.gaussians.checkpoint import load_checkpoint, save_checkpoint
from pastel_core.gaussians.init import gaussians_from_points
from pastel_core.gaussians.model import PARAM_NAMES, GaussianScene, GaussianSet, resolve_device
from pastel_core.refine.guard import Guard, input_weights, seen_points
from pastel_core.stages import Progress


class RefineConfig(BaseModel):
    """Strategic supervision of the 4D Gaussians by the prior's filled videos."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    steps: int = Field(300, ge=0, description="Refinement steps (input frames and trajectory views together).")
    strategic: bool = Field(True, description="False: the prior supervises every pixel (the ablation).")
    unreliable_ssim: float = Field(0.3, ge=-1, le=1, description="epsilon: SSIM below this is unreliable.")
    prior_weight: float = Field(1.0, ge=0, description="Weight of L_refine against the input-frame losses.")
    prior_every: int = Field(2, ge=1, description="Every n-th step is a trajectory view.")
    seed: int = Field(1, description="Seed of the view order and of the seed subset.")
    lr_scale: float = Field(0.3, gt=0, description="The fit's learning rates are scaled by this (a fresh Adam "
                                                   "would otherwise shake the converged fit).")
    seed_every: int = Field(4, ge=1, description="Seed Gaussians from every n-th step of each trajectory.")
    seed_stride: int = Field(2, ge=1, description="Pixel grid of the seeds.")
    max_seed_gaussians: int = Field(20000, ge=0, description="At most this many seeded Gaussians.")
    seed_opacity: float = Field(0.5, gt=0, lt=1, description="Initial opacity of the seeds.")
    cull_seen_seeds: bool = Field(True, description="Drop the seeds an input frame sees (in its image, not "
                                                    "behind the fitted scene's depth there), then those that still "
                                                    "paint one (guard.py): seeds stand for what no input frame saw.")
    guard: bool = Field(True, description="Covisible guard: trajectory views do not change the Gaussians an "
                                           "input frame paints (guard.py).")
    guard_frames: int = Field(64, ge=1, description="Input frames (evenly spaced) the seed culling and the guard "
                                                    "read: each costs a render, and neighbouring frames of a video "
                                                    "see nearly the same.")
    guard_min_weight: float = Field(0.01, gt=0, description="Pixels' worth of blending weight in one input frame "
                                                            "that make a Gaussian seen.")


def refine_masks(model: GaussianScene, cams: np.ndarray, Ks: np.ndarray, times: tuple[int, ...], warped: np.ndarray,
                 valid: np.ndarray, epsilon: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(invisible, unreliable) bool [L, H, W] of one trajectory from the current render."""
    unreliable = np.zeros(valid.shape, bool)
    with torch.no_grad():
        for i, t in enumerate(times):
            device = model.static.means.device
            out = model.render(t, torch.from_numpy(cams[i][None]).float().to(device),
                               torch.from_numpy(Ks[i][None]).float().to(device), width, height)
            render = out.rgb[0].clamp(0, 1).permute(2, 0, 1)[None]
            target = torch.from_numpy(warped[i]).float().permute(2, 0, 1)[None].to(device) / 255.0
            ssim_map = kornia.metrics.ssim(render, target, 11)[0].mean(0)
            unreliable[i] = (ssim_map < epsilon).cpu().numpy()
    return ~valid, unreliable


def fill_far(depth_m: np.ndarray, max_iterations: int = 256) -> np.ndarray:
    """Holes filled outwards from their border with the farthest neighbouring depth (3x3 max filter).

    Holes in a warp are mostly disocclusions, whose hidden surface lies behind the occluder: the far
    side of the border is the better guess, and seeds then do not float in front of the background.
    """
    depth = depth_m.astype(np.float32).copy()
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(max_iterations):
        holes = depth <= 0
        if not holes.any():
            break
        grown = cv2.dilate(depth, kernel)
        depth[holes] = grown[holes]
    if (depth <= 0).any():
        depth[depth <= 0] = float(np.median(depth_m[depth_m > 0]))
    return depth


def seed_points(invisible: np.ndarray, depth_m: np.ndarray, rgb: np.ndarray, cam_from_world: np.ndarray,
                K: np.ndarray, stride: int) -> SplatPoints:
    """World points at the invisible pixels of one view, at the far depth of the hole's border."""
    valid = depth_m > 0
    if not valid.any() or not invisible.any():
        return SplatPoints(torch.zeros(0, 3), torch.zeros(0, 3, dtype=torch.uint8), torch.zeros(0))
    filled = fill_far(depth_m)
    grid = np.zeros_like(invisible)
    grid[::stride, ::stride] = True
    v, u = np.nonzero(invisible & grid)
    z = filled[v, u].astype(np.float64)
    rays = np.linalg.inv(K) @ np.stack([u, v, np.ones_like(u)]).astype(np.float64)
    points_in_cam = rays * z
    world_from_cam = np.linalg.inv(cam_from_world)
    points = (world_from_cam[:3, :3] @ points_in_cam + world_from_cam[:3, 3:]).T
    spacing = z * stride / K[0, 0]
    return SplatPoints(torch.from_numpy(points).float(), torch.from_numpy(rgb[v, u].copy()),
                       torch.from_numpy(spacing).float())


def add_static(model: GaussianScene, seeds: GaussianSet) -> None:
    s = model.static
    model.static = GaussianSet(*(torch.cat([getattr(s, n).detach(), getattr(seeds, n).detach().to(s.means.device)])
                                 for n in PARAM_NAMES))


def refine_stage(scene: SceneArtifact, fitted: GaussianSceneArtifact, plan: TrajectoryArtifact,
                 expanded: ExpandArtifact, filled: PriorArtifact, cfg: RefineConfig, fit_cfg: FitConfig,
                 store: ArtifactStore, progress: Progress | None = None) -> GaussianSceneArtifact:
    """The fitted scene trained on, under strategic supervision by the prior's filled videos; ``fit_cfg``:
    the fit's settings, whose loop the refinement continues (its learning rates scaled by
    ``cfg.lr_scale``)."""
    device = resolve_device(fit_cfg.device)
    model = load_checkpoint(fitted.checkpoint, store).to(device)
    train = TrainingViews(scene, store, device)
    prior_views: list[tuple] = []  # (t, cam_from_world, K, target uint8, mask): Views are built per step
    seeds: list[SplatPoints] = []
    invisible_px = unreliable_px = union_px = total_px = 0
    for record, warped, video in zip(plan.trajectories, expanded.trajectories, filled.trajectories, strict=True):
        width, height = record.width_px, record.height_px
        if (width, height) != (train.split.width, train.split.height):
            raise StageError(f"scene {scene.source.name}: trajectory {record.index} is {width}x{height} but the "
                             f"input frames are {train.split.width}x{train.split.height}")
        cams, Ks = store.get_array(record.cam_from_world), store.get_array(record.intrinsics)
        rgb, valid = store.get_array(warped.rgb), store.get_array(warped.valid)
        invisible, unreliable = refine_masks(model, cams, Ks, record.source_frames, rgb, valid, cfg.unreliable_ssim,
                                             width, height)
        mask = invisible | unreliable if cfg.strategic else np.ones_like(valid)
        invisible_px, unreliable_px = invisible_px + int(invisible.sum()), unreliable_px + int(unreliable.sum())
        union_px, total_px = union_px + int(mask.sum()), total_px + mask.size
        target = store.get_array(video.rgb)
        depth = store.get_array(warped.depth_m)
        seeds += [seed_points(invisible[i], depth[i], target[i], cams[i], Ks[i], cfg.seed_stride)
                  for i in range(len(cams)) if i % cfg.seed_every == 0 or i == len(cams) - 1]
        prior_views += [(t, cams[i], Ks[i], target[i], mask[i]) for i, t in enumerate(record.source_frames)]
    num_train = len(train)
    # the input frames the seed culling and the guard read (evenly spaced, at most guard_frames)
    inputs = [train(i) for i in sorted({round(x) for x in np.linspace(0, num_train - 1, cfg.guard_frames)})
              ] if cfg.guard or cfg.cull_seen_seeds else []
    gen = torch.Generator().manual_seed(cfg.seed)
    seeded = SplatPoints.concat(seeds) if seeds else None
    num_seeds = num_culled = 0
    if seeded is not None and len(seeded.points_in_world) and cfg.max_seed_gaussians:
        if len(seeded.points_in_world) > cfg.max_seed_gaussians:
            keep = torch.randperm(len(seeded.points_in_world), generator=gen)[:cfg.max_seed_gaussians].sort().values
            seeded = SplatPoints(seeded.points_in_world[keep], seeded.rgb[keep], seeded.spacing_m[keep])
        if cfg.cull_seen_seeds:
            seen = seen_points(seeded.points_in_world.to(device), model, inputs,
                               train.split.width, train.split.height, backend=fit_cfg.backend).cpu()
            num_culled = int(seen.sum())
            seeded = SplatPoints(seeded.points_in_world[~seen], seeded.rgb[~seen], seeded.spacing_m[~seen])
        num_seeds = len(seeded.points_in_world)
        add_static(model, gaussians_from_points(seeded, cfg.seed_opacity))

    def sampler(step: int) -> int:
        if prior_views and step % cfg.prior_every == cfg.prior_every - 1:
            return num_train + int(torch.randint(len(prior_views), (1,), generator=gen))
        return int(torch.randint(num_train, (1,), generator=gen))

    guard = None
    if (cfg.guard or cfg.cull_seen_seeds) and prior_views:
        weights = input_weights(model, inputs, train.split.width, train.split.height,
                                fit_cfg.backend)
        if cfg.cull_seen_seeds and num_seeds:  # seeds that show through what the input frames saw
            keep = torch.ones(len(weights), dtype=torch.bool, device=weights.device)
            first = len(model.static) - num_seeds
            keep[first:len(model.static)] = weights[first:len(model.static)] < cfg.guard_min_weight
            model.static = GaussianSet(*(getattr(model.static, n).detach()[keep[:len(model.static)]]
                                         for n in PARAM_NAMES))
            dropped = int((~keep).sum())
            weights, num_seeds, num_culled = weights[keep], num_seeds - dropped, num_culled + dropped
        if cfg.guard:
            guard = Guard.from_weights(weights, len(model.static), cfg.guard_min_weight)

    def gradient_filter(i: int, scene: GaussianScene) -> None:
        if guard is not None and i >= num_train:
            guard.drop_gradients(scene)

    def views(i: int) -> View:
        if i < num_train:
            return train(i)
        t, cam, K, target, mask = prior_views[i - num_train]
        to = lambda a: torch.from_numpy(np.ascontiguousarray(a)).to(device)  # noqa: E731
        return View(t=t, cam_from_world=to(cam).float(), K=to(K).float(), rgb=to(target).float() / 255.0,
                    rgb_mask=to(mask), rgb_weight=cfg.prior_weight)

    log = FitLog()
    start = time.perf_counter()
    initial = train_psnr(model, train)
    lrs = {k: getattr(fit_cfg, k) * cfg.lr_scale for k in type(fit_cfg).model_fields if k.startswith("lr_")
           and k != "lr_position_final"}
    loop = LoopOptions(steps=cfg.steps, width=train.split.width, height=train.split.height,
                       extent=scene_extent(model, train.cams))
    optimise(model, views, fit_cfg.model_copy(update=lrs), loop, num_views=num_train + len(prior_views), log=log,
             progress=progress, sampler=sampler, gradient_filter=gradient_filter)
    seconds = time.perf_counter() - start
    losses, figure = save_log(log, store, "refine")
    fit_stats = FitStats(
        steps=cfg.steps, seconds=seconds, steps_per_second=cfg.steps / max(seconds, 1e-9),
        num_static=len(model.static), num_dynamic=len(model.dynamic), num_bases=model.bases.num_bases,
        canonical_t=model.bases.canonical_t, initial_train_psnr=initial, final_train_psnr=train_psnr(model, train),
        final_losses={k: float(np.mean(v[-20:])) for k, v in log.losses.items()}, densify_events=())
    refine_stats = RefineStats(strategic=cfg.strategic, num_prior_views=len(prior_views), num_seeded=num_seeds,
                               num_culled_seeds=num_culled,
                               invisible_fraction=invisible_px / max(total_px, 1),
                               unreliable_fraction=unreliable_px / max(total_px, 1),
                               supervised_fraction=union_px / max(total_px, 1),
                               guarded_fraction=None if guard is None else guard.seen_fraction)
    return GaussianSceneArtifact(checkpoint=save_checkpoint(model, store, "4D Gaussian scene (refined)"), losses=losses,
                                 figures={"loss_curve": figure}, stats=fit_stats, refine=refine_stats)
