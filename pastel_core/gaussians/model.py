"""The dynamic 4D Gaussian scene: static Gaussians in world coordinates, and
dynamic ones in a canonical frame carried to any time by motion bases
(``motion.py``). Parameters are stored before activation: quaternions
(w, x, y, z, normalised when used), log-scales, opacity logits and colour
logits (RGB through a sigmoid, as Shape of Motion does; no SH on CPU).
"""

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
import torch
from jaxtyping import Float
from pydantic import Field
from torch import Tensor, nn

from pastel_core.gaussians.motion import MotionBases
from pastel_core.gaussians.rasterize import Rasterized, rasterize

PARAM_NAMES = ("means", "quats", "log_scales", "opacity_logits", "color_logits")

#: A torch device as the configs name it: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``.
DeviceName = Annotated[str, Field(pattern=r"^(auto|cpu|cuda(:[0-9]+)?)$")]
#: ``rasterize()``'s backends (``auto``: gsplat on CUDA, fused on CPU).
RasterBackend = Literal["auto", "fused", "torch", "gsplat"]


def resolve_device(name: str) -> torch.device:
    """``auto``: CUDA when available, else the CPU; otherwise the named device."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu") if name == "auto" else torch.device(name)


def compute_target(device: str, backend: str = "auto") -> str:
    """What a Gaussian stage computes on, as its cache key holds it: the device type and the rasterizer that
    ``auto`` resolve to here, and the versions of torch and gsplat. A CPU and a GPU worker sharing one store
    render the same scene through different kernels, so the literal ``auto`` settings must not make their
    results interchangeable."""
    from importlib.metadata import PackageNotFoundError, version

    from pastel_core.errors import BackendError
    from pastel_core.gaussians.rasterize.render import select_backend

    resolved = resolve_device(device)
    try:
        raster = select_backend(backend, resolved)
    except BackendError:
        raster = backend  # the stage fails with the reason itself
    try:
        gsplat = version("gsplat")
    except PackageNotFoundError:
        gsplat = "none"
    return f"{resolved.type}:{raster}:torch={torch.__version__}:gsplat={gsplat}"


class GaussianSet(nn.Module):
    def __init__(self, means: Tensor, quats: Tensor, log_scales: Tensor, opacity_logits: Tensor,
                 color_logits: Tensor) -> None:
        super().__init__()
        for name, value in zip(PARAM_NAMES, (means, quats, log_scales, opacity_logits, color_logits), strict=True):
            setattr(self, name, nn.Parameter(value.detach().clone().float()))

    def __len__(self) -> int:
        return self.means.shape[0]


@dataclass(frozen=True)
class GaussiansAt:
    """Activated parameters at one time, static first, ready for ``rasterize``."""

    means: Float[Tensor, "N 3"]
    quats: Float[Tensor, "N 4"]
    scales: Float[Tensor, "N 3"]
    opacities: Float[Tensor, " N"]
    colors: Float[Tensor, "N 3"]
    num_static: int


class GaussianScene(nn.Module):
    def __init__(self, static: GaussianSet, dynamic: GaussianSet, motion_logits: Tensor, bases: MotionBases) -> None:
        super().__init__()
        self.static, self.dynamic, self.bases = static, dynamic, bases
        self.motion_logits = nn.Parameter(motion_logits.detach().clone().float())

    @property
    def num_frames(self) -> int:
        return self.bases.num_frames

    def at_time(self, t: int | float) -> GaussiansAt:
        """The Gaussians at frame ``t``; a fractional ``t`` lies between two frames (the motion bases'
        rotations and translations interpolated linearly)."""
        if not 0 <= t <= self.num_frames - 1:
            raise IndexError(f"time {t} outside the scene's {self.num_frames} frames")
        s, d = self.static, self.dynamic
        means_t, quats_t = self.bases.move(d.means, d.quats, torch.softmax(self.motion_logits, -1), t)
        return GaussiansAt(
            means=torch.cat([s.means, means_t]), quats=torch.cat([s.quats, quats_t]),
            scales=torch.exp(torch.cat([s.log_scales, d.log_scales])),
            opacities=torch.sigmoid(torch.cat([s.opacity_logits, d.opacity_logits])),
            colors=torch.sigmoid(torch.cat([s.color_logits, d.color_logits])), num_static=len(s))

    def render(self, t: int | float, cam_from_world: Float[Tensor, "C 4 4"], K: Float[Tensor, "C 3 3"], width: int,
               height: int, background: Tensor | None = None, backend: str = "auto") -> Rasterized:
        g = self.at_time(t)
        return rasterize(g.means, g.quats, g.scales, g.opacities, g.colors, cam_from_world, K, width, height,
                         background=background, backend=backend)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every parameter as a float32 array (the checkpoint; no pickle)."""
        out = {f"static.{n}": getattr(self.static, n).detach().cpu().numpy() for n in PARAM_NAMES}
        out |= {f"dynamic.{n}": getattr(self.dynamic, n).detach().cpu().numpy() for n in PARAM_NAMES}
        out |= {"motion_logits": self.motion_logits.detach().cpu().numpy(),
                "bases.rot6d": self.bases.rot6d.detach().cpu().numpy(),
                "bases.transl": self.bases.transl.detach().cpu().numpy(),
                "bases.canonical_t": np.array(self.bases.canonical_t)}
        return out

    @staticmethod
    def from_arrays(arrays: dict[str, np.ndarray]) -> "GaussianScene":
        t = lambda k: torch.from_numpy(np.asarray(arrays[k]))  # noqa: E731
        static = GaussianSet(*(t(f"static.{n}") for n in PARAM_NAMES))
        dynamic = GaussianSet(*(t(f"dynamic.{n}") for n in PARAM_NAMES))
        rot6d = t("bases.rot6d")
        bases = MotionBases(rot6d.shape[0], rot6d.shape[1], int(arrays["bases.canonical_t"]))
        with torch.no_grad():
            bases.rot6d.copy_(rot6d)
            bases.transl.copy_(t("bases.transl"))
        return GaussianScene(static, dynamic, t("motion_logits"), bases)
