"""The covisible guard of the refinement: the prior's views may only change
Gaussians the input frames do not already constrain.

A Gaussian's weight in a frame is the sum over the frame's pixels of its
blending weight ``T alpha`` there: how many pixels' worth of the frame it
paints. It is the gradient of the rendered image's sum with respect to the
Gaussian's colour, so one forward and backward pass per frame gives it for
every Gaussian at once, through whichever rasterizer backend the fit uses.

A Gaussian is *seen* when its weight in some input frame reaches
``min_weight`` pixels. On a trajectory view the gradients of seen Gaussians
(and of the motion bases, which move every dynamic Gaussian) are dropped, so
the prior only shapes what no input frame paints: the seeds, and Gaussians
hidden in every input frame. The input frames keep training everything.

``seen_points`` is the geometric test the refinement culls its seeds with:
a point some input frame sees lies in that frame's image, in front of (or
on) the depth the fitted scene renders there.
"""

from dataclasses import dataclass

import torch
from torch import Tensor

from pastel_core.fit.loop import View
from pastel_core.gaussians.model import PARAM_NAMES, GaussianScene
from pastel_core.gaussians.rasterize import rasterize


def input_weights(model: GaussianScene, views: list[View], width: int, height: int,
                  backend: str = "auto") -> Tensor:
    """[N] per Gaussian (static first), its largest weight in pixels over ``views``."""
    best = None
    for view in views:
        g = model.at_time(view.t)
        ones = torch.ones(len(g.means), 1, device=g.means.device, requires_grad=True)
        out = rasterize(g.means.detach(), g.quats.detach(), g.scales.detach(), g.opacities.detach(), ones,
                        view.cam_from_world[None], view.K[None], width, height, backend=backend)
        (weight,) = torch.autograd.grad(out.rgb.sum(), ones)
        weight = weight[:, 0].detach()
        best = weight if best is None else torch.maximum(best, weight)
    if best is None:
        raise ValueError("input_weights needs at least one view")
    return best


def seen_points(points: Tensor, model: GaussianScene, views: list[View], width: int, height: int,
                rel_tol: float = 0.02, backend: str = "auto") -> Tensor:
    """bool [N]: the world points some view sees, i.e. that project into its image in front of, or within
    ``rel_tol`` behind, the depth ``model`` renders there, or where it renders nothing (alpha < 0.5)."""
    seen = torch.zeros(len(points), dtype=torch.bool, device=points.device)
    with torch.no_grad():
        for view in views:
            out = model.render(view.t, view.cam_from_world[None], view.K[None], width, height, backend=backend)
            depth, alpha = out.depth[0], out.alpha[0]
            in_cam = points @ view.cam_from_world[:3, :3].T + view.cam_from_world[:3, 3]
            z = in_cam[:, 2]
            uv = in_cam @ view.K.T
            u = torch.round(uv[:, 0] / z.clamp_min(1e-9)).long()
            v = torch.round(uv[:, 1] / z.clamp_min(1e-9)).long()
            inside = (z > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
            u, v = u.clamp(0, width - 1), v.clamp(0, height - 1)
            visible = (alpha[v, u] < 0.5) | (z <= depth[v, u] * (1 + rel_tol))
            seen |= inside & visible
    return seen


@dataclass(frozen=True)
class Guard:
    """Which Gaussians a trajectory view may not change."""

    seen_static: Tensor  # bool [N_static]
    seen_dynamic: Tensor  # bool [N_dynamic]

    @staticmethod
    def of(model: GaussianScene, views: list[View], width: int, height: int, min_weight: float,
           backend: str = "auto") -> "Guard":
        return Guard.from_weights(input_weights(model, views, width, height, backend), len(model.static),
                                  min_weight)

    @staticmethod
    def from_weights(weights: Tensor, num_static: int, min_weight: float) -> "Guard":
        """From ``input_weights`` (static first)."""
        seen = weights >= min_weight
        return Guard(seen[:num_static], seen[num_static:])

    @property
    def seen_fraction(self) -> float:
        total = len(self.seen_static) + len(self.seen_dynamic)
        return float(self.seen_static.sum() + self.seen_dynamic.sum()) / max(total, 1)

    def drop_gradients(self, model: GaussianScene) -> None:
        """Zero the gradients of the seen Gaussians' parameters and of the motion bases."""
        for gset, seen in ((model.static, self.seen_static), (model.dynamic, self.seen_dynamic)):
            for name in PARAM_NAMES:
                grad = getattr(gset, name).grad
                if grad is not None:
                    grad[seen] = 0
        if model.motion_logits.grad is not None:
            model.motion_logits.grad[self.seen_dynamic] = 0
        if bool(self.seen_dynamic.any()):
            for param in (model.bases.rot6d, model.bases.transl):
                if param.grad is not None:
                    param.grad.zero_()
