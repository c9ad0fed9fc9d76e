"""The generative-prior interface (paper, Sec. 3.3): a warped video in, the
filled video out, at the same size (the paper calls it refined; pastel keeps
"refine" for stage 6b).

Backends are looked up by name and imported lazily (``make_prior``); none of
them ever downloads anything. Inputs follow the paper's storage: values in
[0, 1] and -1 where the warp left a hole, with the input frame each of its
frames shows (its source frame t_l), as stored.
"""

import importlib
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from jaxtyping import Bool, Float, UInt8

from pastel_core.geometry.conventions import INVALID_PIXEL


@dataclass(frozen=True)
class PanoramaLookup:
    """What the ``panorama`` prior reads of the panorama stage (numpy, world metres)."""

    rgb: np.ndarray  # [Hp, Wp, 3] uint8, 0 = unobserved
    distance_m: np.ndarray  # [Hp, Wp] float32, 0 = unobserved
    pano_from_world: np.ndarray  # [4, 4]: rotation and -R P^c
    median_distance_m: float


@dataclass(frozen=True)
class ViewGeometry:
    """The cameras of a video's frames, for priors that use geometry."""

    cam_from_world: Float[np.ndarray, "T 4 4"]
    intrinsics: Float[np.ndarray, "T 3 3"]
    panorama: PanoramaLookup | None = None


@dataclass(frozen=True)
class PriorInputs:
    warped: Float[np.ndarray, "T H W 3"]  # [0, 1]; -1 where invalid
    valid: Bool[np.ndarray, "T H W"]
    sources: UInt8[np.ndarray, "T H W 3"]  # the input frame each frame shows (uint8, as stored)
    prompt: str | None = None
    geometry: ViewGeometry | None = None

    def __post_init__(self) -> None:
        if self.warped.shape[:3] != self.valid.shape or self.warped.shape[-1] != 3:
            raise ValueError(f"warped {self.warped.shape} and valid {self.valid.shape} disagree: "
                             "expected [T, H, W, 3] and [T, H, W]")
        if self.sources.shape != self.warped.shape or self.sources.dtype != np.uint8:
            raise ValueError(f"sources {self.sources.shape} {self.sources.dtype}: expected uint8 "
                             f"{self.warped.shape}, the input frame of each warped frame")
        if not np.all(self.warped[~self.valid] == INVALID_PIXEL):
            raise ValueError("invalid pixels of the warped video must be -1 (the paper's storage)")


@runtime_checkable
class Prior(Protocol):
    name: str

    def fill(self, inputs: PriorInputs) -> Float[np.ndarray, "T H W 3"]:
        """The filled video, float32 in [0, 1], the size of ``inputs.warped``."""
        ...


#: Backend name -> "module:factory" (imported only when chosen).
BACKENDS = {
    "inpaint": "pastel_core.prior.inpaint:InpaintPrior",
    "panorama": "pastel_core.prior.panorama:PanoramaPrior",
    "trajectorycrafter": "pastel_core.prior.trajectorycrafter:TrajectoryCrafterPrior",
}


def make_prior(name: str, **options) -> Prior:
    if name not in BACKENDS:
        raise ValueError(f"unknown prior backend {name!r}: expected one of {sorted(BACKENDS)}")
    module, factory = BACKENDS[name].split(":")
    return getattr(importlib.import_module(module), factory)(**options)
