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


@dataclass(frozen=True)
class Guard:
    """Which Gaussians a trajectory view may not change."""

    seen_static: Tensor  # bool [N_static]
    seen_dynamic: Tensor  # bool [N_dynamic]

    @staticmethod
    def of(model: GaussianScene, views: list[View], width: int, height: int, min_weight: float,
           backend: str = "auto") -> "Guard":
        seen = input_weights(model, views, width, height, backend) >= min_weight
        n = len(model.static)
        return Guard(seen[:n], seen[n:])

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
