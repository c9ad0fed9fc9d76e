"""Named evaluation protocols, because peers differ.

* ``dycheck``: factor 2 (360 x 480); covisibility-masked mPSNR, mSSIM, mLPIPS
  beside the full-image ones; 11-tap Gaussian SSIM as a partial convolution;
  spatial AlexNet LPIPS averaged over the mask.
* ``som``: as dycheck, at factor 1 (720 x 960).
* ``kubric4d``: as dycheck, at factor 1 (576 x 384, the resolution CogNVS
  scores Kubric-4D at), with covisibility masks computed from the multi-view
  depth and the objects' motion (``scenes/kubric_covisibility.py``).
* ``cognvs``: at the given resolution, unmasked; scikit-image's 7 x 7 uniform
  SSIM with sample covariance; non-spatial AlexNet LPIPS.
* ``nvidia``: the Nvidia Dynamic Scenes protocol of DynamicNeRF (Gao et al.
  2021), which the NSFF rows of the literature use: the first rig camera at
  every time step, 480 x 270, unmasked, scikit-image's SSIM, non-spatial
  AlexNet LPIPS.
* ``holdout``: input frames held out of training (``holdout.py``), at the
  input's resolution, unmasked, with DyCheck's SSIM and LPIPS; each also over
  the static region (outside the frame's dynamic mask).

Every number is per frame first, then the mean over a split's frames (a
scene), then the mean over scenes. A metric that cannot be computed (no
LPIPS weights, an empty mask) is ``None`` and its reason is reported.
"""

import math
from dataclasses import dataclass

import numpy as np

from pastel_core.evaluate.holdout import CAVEAT
from pastel_core.evaluate.lpips import AlexLpips, lpips
from pastel_core.evaluate.metrics import covered_windows, psnr, ssim, ssim_map


@dataclass(frozen=True)
class Protocol:
    name: str
    factor: int | None  # the dataset resolution factor its published numbers use (None: as given)
    resolution: tuple[int, int] | None  # (W, H) of the published numbers' images (None: as given)
    masked: bool
    ssim_window: str
    lpips_spatial: bool
    description: str


PROTOCOLS = {
    "dycheck": Protocol("dycheck", 2, (360, 480), True, "gaussian11", True,
                        "DyCheck/MoSca: 2x, covisibility-masked, partial-convolution SSIM, spatial AlexNet LPIPS"),
    "som": Protocol("som", 1, (720, 960), True, "gaussian11", True, "Shape of Motion: as dycheck at 1x"),
    "kubric4d": Protocol("kubric4d", 1, (576, 384), True, "gaussian11", True,
                         "Kubric-4D: 1x (576x384), as dycheck, covisibility from the multi-view depth and the "
                         "objects' motion"),
    "cognvs": Protocol("cognvs", None, None, False, "uniform7", False,
                       "CogNVS: unmasked, scikit-image 7x7 uniform SSIM, non-spatial AlexNet LPIPS"),
    "nvidia": Protocol("nvidia", None, (480, 270), False, "uniform7", False,
                       "Nvidia Dynamic Scenes (DynamicNeRF): the first rig camera at every time, 480x270, unmasked, "
                       "scikit-image 7x7 uniform SSIM, non-spatial AlexNet LPIPS"),
    "holdout": Protocol("holdout", None, None, False, "gaussian11", True,
                        f"every k-th input frame held out of training, full image and static region; {CAVEAT}"),
}
DYCHECK_KEYS = ("psnr", "ssim", "lpips", "mpsnr", "mssim", "mlpips")


def get_protocol(name: str) -> Protocol:
    if name not in PROTOCOLS:
        raise ValueError(f"unknown evaluation protocol {name!r}; expected one of {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def region_ssim(pred: np.ndarray, gt: np.ndarray, region: np.ndarray) -> float | None:
    """SSIM averaged over the windows that hold a region pixel (no DyCheck quirk: empty windows are left out)."""
    values = ssim_map(pred, gt, region)
    covered = covered_windows(region).expand_as(values)
    return float(values[covered].mean()) if bool(covered.any()) else None


def frame_metrics(pred: np.ndarray, gt: np.ndarray, protocol: Protocol, covisible: np.ndarray | None = None,
                  regions: dict[str, np.ndarray] | None = None,
                  lpips_model: AlexLpips | None = None) -> dict[str, float | None]:
    """One frame's metrics: full image, covisibility-masked (dycheck, som) and restricted to each of
    ``regions`` (name -> bool mask: ``psnr_<name>``, ...)."""
    out: dict[str, float | None] = {
        "psnr": _finite(psnr(pred, gt)), "ssim": ssim(pred, gt, window=protocol.ssim_window),
        "lpips": None if lpips_model is None else lpips(lpips_model, pred, gt, spatial=protocol.lpips_spatial)}
    if protocol.masked and covisible is not None:
        out["mpsnr"] = _finite(psnr(pred, gt, covisible)) if covisible.any() else None
        out["mssim"] = ssim(pred, gt, covisible)  # the quirk: 1.0 where no window holds a covisible pixel
        out["mlpips"] = None if lpips_model is None else lpips(lpips_model, pred, gt, covisible)
    for region_name, region in (regions or {}).items():
        has = bool(region.any())
        out[f"psnr_{region_name}"] = _finite(psnr(pred, gt, region)) if has else None
        out[f"ssim_{region_name}"] = region_ssim(pred, gt, region) if has else None
        out[f"lpips_{region_name}"] = None if lpips_model is None or not has else lpips(lpips_model, pred, gt, region)
    return out


def mean_metrics(per_frame: list[dict[str, float | None]]) -> dict[str, float | None]:
    """The mean of each metric over frames; frames where it is undefined (None) are left out."""
    keys = dict.fromkeys(k for frame in per_frame for k in frame)
    out = {}
    for key in keys:
        values = [frame[key] for frame in per_frame if frame.get(key) is not None]
        out[key] = float(np.mean(values)) if values else None
    return out
