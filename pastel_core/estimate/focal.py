"""How far a self-calibrated focal length can be trusted.

Structure from motion with unknown intrinsics (``SIMPLE_PINHOLE``) estimates one focal length from the
whole clip. On casual footage with little parallax it can drift to a degenerate value: the field of view
collapses to a few degrees, or opens past what any lens has. Two checks, neither needing ground truth:

1. **Plausible.** The horizontal field of view lies in ``[min_fov_deg, max_fov_deg]`` (20 to 120 degrees:
   from a phone's telephoto to its ultra-wide).
2. **Repeatable.** The even and the odd frames, each reconstructed on its own, give focal lengths within
   ``max_spread`` (5%) of the whole clip's. Each subset spans the whole clip's parallax with half its frames,
   so a focal length the clip constrains well comes back, and one it barely constrains wanders. (Disjoint
   halves of the clip do not work: each half has half the parallax, and on the 48-frame ``demo`` clip they
   disagreed by 20% with a whole-clip focal length 0.1% off.) A subset that cannot be reconstructed on its
   own says nothing, and the focal length is then not confident either.

A focal length that fails either check is *not confident*. The estimate stage then falls back to the
user's field of view (``ingest.casual.fov_deg``) when one is given, says so, and re-runs SfM with it fixed;
without one, an implausible focal length is an error and a spread one a warning, both naming the fix.
"""

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import FocalVerdict
from pastel_core.errors import StageError
from pastel_core.estimate.poses import ColmapConfig, estimate_poses
from pastel_core.geometry.camera import intrinsics_matrix


class FocalCheckConfig(BaseModel):
    """Checks of a self-calibrated focal length."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    enabled: bool = Field(True, description="Check a self-calibrated focal length (plausible and repeatable).")
    min_fov_deg: float = Field(20.0, gt=0, lt=180, description="Smallest plausible horizontal field of view.")
    max_fov_deg: float = Field(120.0, gt=0, lt=180, description="Largest plausible horizontal field of view.")
    max_spread: float = Field(0.05, gt=0, description="Largest relative difference of a subset's focal length "
                                                      "from the whole clip's.")
    min_subset_frames: int = Field(8, ge=3, description="Subsets shorter than this are not reconstructed (the "
                                                        "check is then not confident).")


def fov_deg(focal_px: float, width: int) -> float:
    """Horizontal field of view (degrees) of a pinhole camera ``width`` pixels wide."""
    return math.degrees(2.0 * math.atan(width / (2.0 * focal_px)))


def focal_from_fov(fov: float, width: int) -> float:
    """Focal length (pixels) of a horizontal field of view ``fov`` (degrees) over ``width`` pixels."""
    return width / (2.0 * math.tan(math.radians(fov) / 2.0))


def plausible_focal(focal_px: float, width: int, cfg: FocalCheckConfig) -> bool:
    """Whether the horizontal field of view of ``focal_px`` lies in the plausible range."""
    return cfg.min_fov_deg <= fov_deg(focal_px, width) <= cfg.max_fov_deg


def judge_focal(focal_px: float, width: int, subsets_px: list[float | None], cfg: FocalCheckConfig) -> FocalVerdict:
    """The verdict on ``focal_px`` from its field of view and the subsets' focal lengths."""
    fov = fov_deg(focal_px, width)
    plausible = plausible_focal(focal_px, width, cfg)
    both = [h for h in subsets_px if h is not None]
    spread = max(abs(h - focal_px) / focal_px for h in both) if len(both) == len(subsets_px) == 2 else None
    if not plausible:
        reason = (f"field of view {fov:.1f} deg is outside the plausible {cfg.min_fov_deg:g} to "
                  f"{cfg.max_fov_deg:g} deg (a degenerate self-calibration)")
    elif spread is None:
        reason = "the even and the odd frames could not both be reconstructed on their own, so nothing confirms it"
    elif spread > cfg.max_spread:
        reason = f"the even and the odd frames alone disagree by {spread:.1%} (more than {cfg.max_spread:.0%})"
    else:
        reason = f"the even and the odd frames alone agree within {spread:.1%}"
    confident = plausible and spread is not None and spread <= cfg.max_spread
    return FocalVerdict(focal_px=focal_px, fov_deg=fov, plausible=plausible, subsets_px=tuple(subsets_px),
                        spread=spread, confident=confident, reason=reason, used="self-calibrated")


def subsets(count: int, cfg: FocalCheckConfig) -> list[np.ndarray]:
    """Frame indices of the clip's even and odd frames; none when a subset would be too short."""
    if count < 2 * cfg.min_subset_frames:
        return []
    return [np.arange(0, count, 2), np.arange(1, count, 2)]


def no_fallback_error(name: str, verdict: FocalVerdict) -> StageError:
    return StageError(f"scene {name}: the self-calibrated focal length {verdict.focal_px:.1f} px cannot be trusted: "
                      f"{verdict.reason}; give the camera's field of view (ingest.casual.fov_deg) or its "
                      "intrinsics (ingest.casual.intrinsics)")


def pinhole_from_fov(fov: float, width: int, height: int, count: int) -> np.ndarray:
    """``[count, 3, 3]`` intrinsics of a centred pinhole with horizontal field of view ``fov`` (pixel centres at
    0, as pastel's)."""
    f = focal_from_fov(fov, width)
    return np.repeat(intrinsics_matrix(f, f, (width - 1) / 2.0, (height - 1) / 2.0).numpy()[None], count, axis=0)


def subset_focals(rgb: np.ndarray, moving: np.ndarray | None, colmap: ColmapConfig, cfg: FocalCheckConfig,
                  name: str) -> list[float | None]:
    """The focal length SfM self-calibrates on the even and on the odd frames alone (None where it fails);
    empty when the clip is too short to split."""
    out: list[float | None] = []
    for part, index in zip(("even", "odd"), subsets(len(rgb), cfg), strict=False):
        try:
            result = estimate_poses(np.asarray(rgb[index]), None, colmap, f"{name} ({part} frames)",
                                    None if moving is None else np.asarray(moving[index]))
            out.append(float(result.intrinsics[0, 0, 0]))
        except StageError:
            out.append(None)
    return out
