"""LPIPS v0.1 with the AlexNet backbone, from local weight files only.

DyCheck and its peers score ``lpips.LPIPS(net="alex", spatial=True)``. That
package cannot be used here: it builds its backbone with torchvision's
``alexnet(pretrained=True)``, which downloads ImageNet weights at run time,
and no torchvision wheel works next to the pinned torch 2.13 CPU build. So the network is written out here,
layer for layer as torchvision's AlexNet ``features`` and LPIPS's
``ScalingLayer``, channel normalisation and 1x1 linear heads, and its weights
are loaded from two local files:

* ``alexnet``: torchvision's checkpoint ``alexnet-owt-7be5be79.pth`` (keys
  ``features.{0,3,6,8,10}.{weight,bias}``), looked for in
  ``$TORCH_HOME/hub/checkpoints/`` when not given;
* ``linear``: LPIPS's ``weights/v0.1/alex.pth`` (keys
  ``lin{0..4}.model.1.weight``), the ``lpips`` package's own file when it is
  installed and none is given.

When either is missing, ``load_lpips`` raises ``LpipsUnavailable`` naming the
files, and evaluations report LPIPS as unavailable with that reason, never as
a number.

``spatial=True`` as DyCheck: each layer's distance map is upsampled
(bilinear, ``align_corners=False``) to the input size and summed; inputs are
``2 x - 1``. Masked LPIPS multiplies both images by the mask before the
network and averages the map over the mask.
"""

import importlib.util
import os
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from pastel_core.errors import PastelError
from pastel_core.evaluate.metrics import masked_mean, quantize

ALEXNET_FILE = "alexnet-owt-7be5be79.pth"
# (out channels, kernel, stride, padding) of torchvision AlexNet's convolutions, and the index of each in
# ``features``; LPIPS taps the ReLU after each one.
_CONVS = ((64, 11, 4, 2, 0), (192, 5, 1, 2, 3), (384, 3, 1, 1, 6), (256, 3, 1, 1, 8), (256, 3, 1, 1, 10))
_SHIFT = (-0.030, -0.088, -0.188)
_SCALE = (0.458, 0.448, 0.450)


class LpipsUnavailable(PastelError):
    """LPIPS weights are not on this machine."""


def default_alexnet_path() -> Path:
    torch_home = Path(os.environ.get("TORCH_HOME", Path.home() / ".cache" / "torch"))
    return torch_home / "hub" / "checkpoints" / ALEXNET_FILE


def default_linear_path() -> Path | None:
    """The installed ``lpips`` package's ``weights/v0.1/alex.pth``, found without importing it."""
    spec = importlib.util.find_spec("lpips")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations))) / "weights" / "v0.1" / "alex.pth"


class AlexLpips(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        chans = 3
        self.convs = nn.ModuleList()
        for out, kernel, stride, pad, _ in _CONVS:
            self.convs.append(nn.Conv2d(chans, out, kernel, stride, pad))
            chans = out
        self.lins = nn.ModuleList(nn.Conv2d(c[0], 1, 1, bias=False) for c in _CONVS)
        self.register_buffer("shift", torch.tensor(_SHIFT).reshape(1, 3, 1, 1))
        self.register_buffer("scale", torch.tensor(_SCALE).reshape(1, 3, 1, 1))

    def features(self, x: Tensor) -> list[Tensor]:
        x = (x - self.shift) / self.scale
        out = []
        for i, conv in enumerate(self.convs):
            if i in (1, 2):  # max-pool before conv2 and conv3, as AlexNet's features[2] and [5]
                x = nn.functional.max_pool2d(x, 3, 2)
            x = torch.relu(conv(x))
            out.append(x)
        return out

    def layer_distances(self, img0: Tensor, img1: Tensor) -> list[Tensor]:
        """Per tapped layer, the weighted squared difference of channel-normalised features [B, 1, h, w]."""
        out = []
        for f0, f1, lin in zip(self.features(img0), self.features(img1), self.lins, strict=True):
            n0 = f0 / (torch.sqrt((f0**2).sum(1, keepdim=True)) + 1e-10)
            n1 = f1 / (torch.sqrt((f1**2).sum(1, keepdim=True)) + 1e-10)
            out.append(lin((n0 - n1) ** 2))
        return out

    def forward(self, img0: Tensor, img1: Tensor) -> Tensor:
        """Spatial LPIPS map [B, 1, H, W] of images in [-1, 1], [B, 3, H, W]."""
        return sum(nn.functional.interpolate(d, size=img0.shape[2:], mode="bilinear", align_corners=False)
                   for d in self.layer_distances(img0, img1))


def load_lpips(alexnet: Path | None = None, linear: Path | None = None) -> AlexLpips:
    alexnet = Path(alexnet) if alexnet else default_alexnet_path()
    linear = Path(linear) if linear else default_linear_path()
    missing = [] if alexnet.is_file() else [f"AlexNet backbone {alexnet}"]
    if linear is None:
        missing.append("LPIPS v0.1 alex.pth (no path given, and the lpips package is not installed)")
    elif not linear.is_file():
        missing.append(f"LPIPS linear heads {linear}")
    if missing:
        raise LpipsUnavailable("LPIPS weights missing: " + ", ".join(missing) +
                               " (give evaluate.lpips_alexnet and evaluate.lpips_linear)")
    model = AlexLpips()
    backbone = torch.load(alexnet, map_location="cpu", weights_only=True)
    heads = torch.load(linear, map_location="cpu", weights_only=True)
    try:
        for conv, (*_, index) in zip(model.convs, _CONVS, strict=True):
            conv.weight.data.copy_(backbone[f"features.{index}.weight"])
            conv.bias.data.copy_(backbone[f"features.{index}.bias"])
        for k, lin in enumerate(model.lins):
            lin.weight.data.copy_(heads[f"lin{k}.model.1.weight"])
    except (KeyError, RuntimeError) as err:
        raise LpipsUnavailable(f"LPIPS weights in {alexnet} / {linear} do not match AlexNet LPIPS v0.1: {err}") \
            from err
    return model.eval()


@torch.inference_mode()
def lpips(model: AlexLpips, pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None,
          spatial: bool = True) -> float:
    """DyCheck's (m)LPIPS of quantised [H, W, 3] images: both masked, map averaged over the mask.

    ``spatial=False`` averages each layer's map before summing (``lpips.LPIPS(spatial=False)``, CogNVS).
    """
    m = np.ones(np.shape(gt)[:2]) if mask is None else quantize(mask)
    to_tensor = lambda x: torch.from_numpy(quantize(x) * m[..., None] * 2 - 1).float().permute(2, 0, 1)[None]  # noqa: E731
    a, b = to_tensor(pred), to_tensor(gt)
    if not spatial:
        return float(sum(float(d.mean()) for d in model.layer_distances(a, b)))
    return masked_mean(model(a, b)[0, 0].double().numpy()[..., None], m)
