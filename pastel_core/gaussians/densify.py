"""Adaptive density control (3DGS, as gsplat's default strategy does it):
screen-space gradient statistics, then clone, split and prune, with the Adam
moments of surviving Gaussians carried over (new ones start at zero).

* Statistic: the mean over steps where a Gaussian was visible of
  ``|dL/d means2d|`` scaled to normalised device units (x W/2, y H/2), as
  gsplat's strategies read it.
* Clone: above ``grad_threshold`` and no larger than ``dense_fraction`` of the
  scene extent: a copy at the same place (the optimiser then separates them).
* Split: above the threshold and larger: two samples from the Gaussian, scales
  divided by 1.6.
* Prune: opacity below ``min_opacity``.
* Budget: new Gaussians only while the set is below ``max_gaussians``
  (highest gradients first).
"""

from dataclasses import dataclass

import torch
from torch import Tensor

from pastel_core.gaussians.model import PARAM_NAMES, GaussianScene, GaussianSet
from pastel_core.geometry.se3 import quat_to_rotmat


@dataclass
class GradStats:
    total: Tensor  # [N] accumulated gradient norms
    count: Tensor  # [N] steps visible

    @staticmethod
    def zeros(n: int, device: torch.device | str = "cpu") -> "GradStats":
        return GradStats(torch.zeros(n, device=device), torch.zeros(n, device=device))

    def add(self, means2d_grad: Tensor, visible: Tensor, width: int, height: int) -> None:
        scaled = means2d_grad * torch.tensor([width / 2, height / 2], device=means2d_grad.device)
        self.total += torch.where(visible, scaled.norm(dim=-1), 0.0)
        self.count += visible.float()

    def mean(self) -> Tensor:
        return self.total / self.count.clamp_min(1)


@dataclass(frozen=True)
class DensifyConfig:
    grad_threshold: float
    dense_fraction: float
    min_opacity: float
    max_gaussians: int


def densify_set(scene: GaussianScene, which: str, stats: Tensor, cfg: DensifyConfig, extent: float,
                optimizer: torch.optim.Optimizer, generator: torch.Generator) -> dict[str, int]:
    """Clone, split and prune the ``static`` or ``dynamic`` set; returns the counts."""
    gset: GaussianSet = getattr(scene, which)
    n = len(gset)
    if n == 0:
        return {"cloned": 0, "split": 0, "pruned": 0}
    with torch.no_grad():
        opacity = torch.sigmoid(gset.opacity_logits)
        big = torch.exp(gset.log_scales).max(1).values > cfg.dense_fraction * extent
        hot = stats >= cfg.grad_threshold
        room = max(0, cfg.max_gaussians - (len(scene.static) + len(scene.dynamic)))
        candidates = torch.nonzero(hot)[:, 0]
        candidates = candidates[torch.argsort(stats[candidates], descending=True)][:room]
        clone = candidates[~big[candidates]]
        split = candidates[big[candidates]]
        pruned = opacity < cfg.min_opacity
        pruned[split] = True  # a split Gaussian is replaced by its two samples
        keep = ~pruned
        # Split: two samples from each Gaussian, scales / 1.6.
        rot = quat_to_rotmat(gset.quats[split])
        scales = torch.exp(gset.log_scales[split])
        samples = torch.randn(2, len(split), 3, generator=generator).to(scales.device) * scales
        split_means = (gset.means[split][None] + (rot[None] @ samples[..., None])[..., 0]).reshape(-1, 3)
        new = {"means": torch.cat([gset.means[clone], split_means]),
               "quats": torch.cat([gset.quats[clone], gset.quats[split].repeat(2, 1)]),
               "log_scales": torch.cat([gset.log_scales[clone], (gset.log_scales[split] - torch.log(
                   torch.tensor(1.6))).repeat(2, 1)]),
               "opacity_logits": torch.cat([gset.opacity_logits[clone], gset.opacity_logits[split].repeat(2)]),
               "color_logits": torch.cat([gset.color_logits[clone], gset.color_logits[split].repeat(2, 1)])}
        if which == "dynamic":
            added = torch.cat([scene.motion_logits[clone], scene.motion_logits[split].repeat(2, 1)])
            _replace_param(scene, "motion_logits", keep, added, optimizer)
        for name in PARAM_NAMES:
            _replace_param(gset, name, keep, new[name], optimizer)
    return {"cloned": int(len(clone)), "split": int(len(split)), "pruned": int(pruned.sum()) - int(len(split))}


def _replace_param(owner: torch.nn.Module, name: str, keep: Tensor, added: Tensor,
                   optimizer: torch.optim.Optimizer) -> None:
    param = getattr(owner, name)
    fresh = torch.nn.Parameter(torch.cat([param.data[keep], added.to(param.dtype)]))
    for group in optimizer.param_groups:
        group["params"] = [fresh if p is param else p for p in group["params"]]
    state = optimizer.state.pop(param, None)
    if state is not None:
        for key in ("exp_avg", "exp_avg_sq"):
            state[key] = torch.cat([state[key][keep], torch.zeros_like(added)])
        optimizer.state[fresh] = state
    setattr(owner, name, fresh)
