"""The input frames as supervision views, and what the fit and the
refinement report of them (training PSNR, loss curves)."""

import json

import numpy as np
import torch

from pastel_core.artifacts.models import ArtifactRef, MediaType, SceneArtifact
from pastel_core.evaluate.metrics import psnr
from pastel_core.fileio.images import encode_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fit.loop import FitLog, View, valid_median
from pastel_core.gaussians.model import GaussianScene
from pastel_core.viz.loss_curve import loss_curve_figure


class TrainingViews:
    """The input frames as supervision views (targets read from memory maps on demand)."""

    def __init__(self, scene: SceneArtifact, store: ArtifactStore, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        train = scene.splits["train"]
        self.split = train
        self.rgb = store.get_array(train.rgb, mmap=True)
        self.depth = None if train.depth_m is None else store.get_array(train.depth_m, mmap=True)
        self.dynamic = None if train.dynamic_mask is None else store.get_array(train.dynamic_mask, mmap=True)
        self.cams = torch.from_numpy(store.get_array(train.cam_from_world)).float().to(self.device)
        self.Ks = torch.from_numpy(store.get_array(train.intrinsics)).float().to(self.device)
        self._depth_scale: dict[int, float] = {}  # per frame, the median of its valid depth (the loss's scale)

    def __len__(self) -> int:
        return len(self.cams)

    def __call__(self, i: int) -> View:
        to = lambda a: torch.from_numpy(np.array(a)).to(self.device)  # noqa: E731
        depth = None if self.depth is None else to(self.depth[i])
        if depth is not None and i not in self._depth_scale:
            self._depth_scale[i] = valid_median(depth)
        return View(t=i, cam_from_world=self.cams[i], K=self.Ks[i], rgb=to(self.rgb[i]).float() / 255.0,
                    depth_m=depth, depth_scale=self._depth_scale.get(i),
                    dynamic_mask=None if self.dynamic is None else to(self.dynamic[i]))


def train_psnr(scene: GaussianScene, views: TrainingViews, every: int = 4) -> float:
    """Mean PSNR over every ``every``-th training frame, rendered at its own time and camera."""
    values = []
    with torch.no_grad():
        for i in range(0, len(views), every):
            out = scene.render(i, views.cams[i][None], views.Ks[i][None], views.split.width, views.split.height)
            rendered = np.asarray(out.rgb[0].clamp(0, 1).cpu().numpy() * 255, np.uint8)
            values.append(psnr(rendered, np.asarray(views.rgb[i])))
    return float(np.mean(values))


def save_log(log: FitLog, store: ArtifactStore, title: str) -> tuple[ArtifactRef, ArtifactRef]:
    losses = store.put_bytes(json.dumps({"steps": log.steps, "losses": log.losses}).encode(), MediaType.JSON,
                             f"{title} loss curves")
    figure = store.put_bytes(encode_png(loss_curve_figure(log.steps, log.losses, title)), MediaType.PNG,
                             f"{title} loss curves figure")
    return losses, figure
