"""The optimisation loop of the 4D Gaussian scene: the fit to the input frames
(stage ``fit``), which the refinement (stage ``refine``) continues.

Per step, one training frame t (a fixed-seed permutation per epoch):

* colour: ``0.8 L1 + 0.2 (1 - SSIM)`` (kornia's SSIM, 11-tap Gaussian; on the CPU
  fused in Numba, ``ssim.py``);
* depth: L1 of rendered vs. input z-depth over valid pixels, divided by the
  frame's median depth (so the weight does not depend on the scene's scale);
* mask: MSE between the rendered alpha of the dynamic Gaussians (an extra
  colour channel that is 1 on dynamic Gaussians) and the dynamic mask;
* motion: the second difference over time of the motion bases;
* rigidity (off by default): the change of the distances between each
  dynamic Gaussian and its nearest neighbours from the canonical frame to
  frame t (``motion.isometry_loss``; the neighbours are found again after
  each densification).

Adam with per-parameter learning rates (position ones scaled by the scene
extent, as 3DGS does); adaptive density control (``densify.py``) every
``densify_every`` steps within ``[densify_from, densify_until)``. Seeds are
fixed, and the loop runs under ``torch.use_deterministic_algorithms``: without
it, with 2 threads, two runs of the demo fit differed from the second step on
(a default CPU backward kernel, most likely the accumulating ``index_put_`` of
the per-pair gathers, sums in a varying order); with it they are
bit-identical, at no measurable cost (the raster benchmark step, side by side).
"""

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import torch
from torch import Tensor

from pastel_core.fit.config import FitConfig
from pastel_core.fit.ssim import ssim_mean
from pastel_core.gaussians.densify import DensifyConfig, GradStats, densify_set
from pastel_core.gaussians.model import GaussianScene
from pastel_core.gaussians.motion import isometry_loss, nearest_neighbours
from pastel_core.gaussians.rasterize import Rasterized, rasterize


@dataclass(frozen=True)
class View:
    """A supervision image: camera, time and targets (None where absent)."""

    t: int
    cam_from_world: Tensor  # [4, 4]
    K: Tensor  # [3, 3]
    rgb: Tensor  # [H, W, 3] in [0, 1]
    depth_m: Tensor | None = None  # [H, W], 0 = invalid
    depth_scale: float | None = None  # the median of depth_m's valid pixels (computed from it when None)
    dynamic_mask: Tensor | None = None  # [H, W] bool
    rgb_mask: Tensor | None = None  # [H, W] bool: where the colour loss applies (None = everywhere)
    rgb_weight: float = 1.0  # weight of this view's colour term (the refinement's prior views)


@dataclass
class FitLog:
    steps: list[int] = field(default_factory=list)
    losses: dict[str, list[float]] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)

    def record(self, step: int, terms: dict[str, float]) -> None:
        self.steps.append(step)
        for k, v in terms.items():
            self.losses.setdefault(k, []).append(v)


def scene_extent(scene: GaussianScene, cams: Tensor) -> float:
    """Radius of the camera centres and static means around their centroid (3DGS's ``cameras_extent``)."""
    centres = torch.linalg.inv(cams)[:, :3, 3]
    pts = torch.cat([centres, scene.static.means.detach()]) if len(scene.static) else centres
    return float(torch.quantile((pts - pts.mean(0)).norm(dim=-1), 0.9).clamp_min(1e-3))


def make_optimizer(scene: GaussianScene, cfg: FitConfig, extent: float) -> torch.optim.Adam:
    groups = []
    for gset in (scene.static, scene.dynamic):
        groups += [{"params": [gset.means], "lr": cfg.lr_means * extent, "position": True},
                   {"params": [gset.quats], "lr": cfg.lr_quats},
                   {"params": [gset.log_scales], "lr": cfg.lr_scales},
                   {"params": [gset.opacity_logits], "lr": cfg.lr_opacity},
                   {"params": [gset.color_logits], "lr": cfg.lr_colors}]
    groups += [{"params": [scene.motion_logits], "lr": cfg.lr_motion_logits},
               {"params": [scene.bases.rot6d], "lr": cfg.lr_bases},
               {"params": [scene.bases.transl], "lr": cfg.lr_bases * extent, "position": True}]
    return torch.optim.Adam(groups, eps=1e-15)


def rgb_loss(render: Tensor, target: Tensor, ssim_weight: float, mask: Tensor | None = None) -> Tensor:
    """``(1 - w) L1 + w (1 - SSIM)`` of [H, W, 3] images; with a mask, both are masked first (L_refine)."""
    if mask is not None:
        render, target = render * mask[..., None], target * mask[..., None]
    l1 = (render - target).abs().mean()
    if ssim_weight == 0:
        return l1
    ssim = ssim_mean(render, target)
    return (1 - ssim_weight) * l1 + ssim_weight * (1 - ssim)


def valid_median(target: Tensor) -> float | None:
    """The median of the target depth's valid pixels (> 0), the depth term's scale; None where none is valid."""
    valid = target > 0
    return float(target[valid].median()) if bool(valid.any()) else None


def depth_loss(depth: Tensor, target: Tensor, scale: float | None = None) -> Tensor | None:
    """The mean absolute depth error over the target's valid pixels (> 0), divided by ``scale`` (default: the
    median of the valid target depth); None where no pixel is valid."""
    valid = target > 0
    count = int(valid.sum())
    if count == 0:
        return None
    if scale is None:
        scale = valid_median(target)
    # a masked sum: boolean indexing cost as much again, with its backward
    return torch.where(valid, (depth - target).abs(), 0.0).sum() / (count * scale)


def view_loss(scene: GaussianScene, view: View, cfg: FitConfig, width: int, height: int,
              neighbours: Tensor | None = None) -> tuple[Tensor, dict[str, float], Rasterized]:
    """The step's loss terms on ``view``; ``neighbours`` ([N_dynamic, k]) for the rigidity term."""
    g = scene.at_time(view.t)
    dynamic_flag = g.means.new_zeros(len(g.means), 1)
    dynamic_flag[g.num_static:] = 1.0
    out = rasterize(g.means, g.quats, g.scales, g.opacities, torch.cat([g.colors, dynamic_flag], 1),
                    view.cam_from_world[None], view.K[None], width, height,
                    background=torch.tensor([*cfg.background, 0.0], device=g.means.device), backend=cfg.backend)
    if out.means2d.requires_grad:
        out.means2d.retain_grad()
    rgb, dyn_alpha, depth = out.rgb[0, ..., :3], out.rgb[0, ..., 3], out.depth[0]
    key = "rgb" if view.rgb_mask is None else "refine"
    terms = {key: view.rgb_weight * rgb_loss(rgb, view.rgb, cfg.ssim_weight, view.rgb_mask)}
    if view.depth_m is not None and cfg.depth_weight > 0:
        term = depth_loss(depth, view.depth_m, view.depth_scale)
        if term is not None:
            terms["depth"] = cfg.depth_weight * term
    if view.dynamic_mask is not None and cfg.mask_weight > 0:
        terms["mask"] = cfg.mask_weight * (dyn_alpha - view.dynamic_mask.float()).square().mean()
    if cfg.motion_weight > 0:
        terms["motion"] = cfg.motion_weight * scene.bases.acceleration_loss()
    if cfg.rigidity_weight > 0 and neighbours is not None and len(scene.dynamic):
        terms["rigidity"] = cfg.rigidity_weight * isometry_loss(scene.dynamic.means, g.means[g.num_static:],
                                                                neighbours)
    total = sum(terms.values())
    return total, {k: float(v.detach()) for k, v in terms.items()}, out


Sampler = Callable[[int], int]
#: Called after each backward pass with the step's view index and the scene: may edit the gradients (the
#: refinement's covisible guard drops some on trajectory views).
GradientFilter = Callable[[int, GaussianScene], None]


def epoch_sampler(num_views: int, generator: torch.Generator) -> Sampler:
    """View indices in a fresh random permutation per epoch."""
    order: list[int] = []

    def sample(_step: int) -> int:
        if not order:
            order.extend(torch.randperm(num_views, generator=generator).tolist())
        return order.pop()

    return sample


@contextlib.contextmanager
def deterministic(device: torch.device) -> Iterator[None]:
    """``torch.use_deterministic_algorithms(True)`` inside on CPU (CUDA's ``index_add_`` has no deterministic
    path), the caller's setting restored after."""
    if device.type != "cpu":
        yield
        return
    before = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(before)


@dataclass(frozen=True)
class LoopOptions:
    """What one run of the loop covers: its steps, the image size and the scene's scale."""

    steps: int
    width: int
    height: int
    extent: float  # scene_extent(): scales the position learning rates and the densification thresholds
    densify: bool = False  # adaptive density control within [cfg.densify_from, cfg.densify_until)
    start_step: int = 0  # the first step's number (the learning-rate decay starts there)


def optimise(scene: GaussianScene, views: Callable[[int], View], cfg: FitConfig, options: LoopOptions, *,
             num_views: int, log: FitLog, progress: Callable[[int, int, dict], None] | None = None,
             sampler: Sampler | None = None, gradient_filter: GradientFilter | None = None) -> GaussianScene:
    """``options.steps`` Adam steps over views ``0 .. num_views - 1`` (``views(i)`` builds view i), in the order
    of ``sampler(step)`` (default: one random permutation per epoch); ``gradient_filter(i, scene)`` after each
    backward pass."""
    steps, width, height, extent, start_step = (options.steps, options.width, options.height, options.extent,
                                                options.start_step)
    with deterministic(scene.static.means.device):
        torch.manual_seed(cfg.seed)
        gen = torch.Generator().manual_seed(cfg.seed)
        optimizer = make_optimizer(scene, cfg, extent)
        dcfg = DensifyConfig(cfg.grad_threshold, cfg.dense_fraction, cfg.min_opacity, cfg.max_gaussians)
        device = scene.static.means.device
        stats = GradStats.zeros(len(scene.static) + len(scene.dynamic), device)
        sampler = sampler or epoch_sampler(num_views, gen)
        neighbours = None
        for group in optimizer.param_groups:
            group["initial_lr"] = group["lr"]
        for step in range(start_step, start_step + steps):
            decay = cfg.lr_position_final ** ((step - start_step) / max(steps - 1, 1))
            for group in optimizer.param_groups:
                if group.get("position"):
                    group["lr"] = group["initial_lr"] * decay
            index = sampler(step)
            view = views(index)
            optimizer.zero_grad(set_to_none=True)
            if cfg.rigidity_weight > 0 and neighbours is None:
                neighbours = nearest_neighbours(scene.dynamic.means.detach(), cfg.rigidity_neighbours)
            loss, terms, out = view_loss(scene, view, cfg, width, height, neighbours)
            loss.backward()
            if gradient_filter is not None:
                gradient_filter(index, scene)
            optimizer.step()
            log.record(step, {"total": float(loss.detach()), **terms})
            if options.densify and out.means2d.grad is not None:
                stats.add(out.means2d.grad[0].detach(), out.radii[0].detach().gt(0).all(-1), width, height)
                if cfg.densify_from <= step < cfg.densify_until and (step + 1) % cfg.densify_every == 0:
                    n_static = len(scene.static)
                    mean = stats.mean()
                    events = {"step": step}
                    for which, part in (("static", mean[:n_static]), ("dynamic", mean[n_static:])):
                        events[which] = densify_set(scene, which, part, dcfg, extent, optimizer, gen)
                    events["gaussians"] = len(scene.static) + len(scene.dynamic)
                    log.events.append(events)
                    stats = GradStats.zeros(len(scene.static) + len(scene.dynamic), device)
                    neighbours = None  # the dynamic set changed: its neighbours are found again
            if progress is not None:
                progress(step + 1 - start_step, steps, terms)
        return scene
