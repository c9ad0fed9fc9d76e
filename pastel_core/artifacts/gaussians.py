"""Manifests of the 4D Gaussian stages (paper, Sec. 3.3, second half)."""

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class FitStats(BaseModel):
    model_config = _FROZEN
    steps: int = Field(ge=0, description="Optimisation steps.")
    seconds: float = Field(ge=0, description="Wall time of the optimisation.")
    steps_per_second: float = Field(ge=0, description="Optimisation steps per second.")
    num_static: int = Field(ge=0, description="Static Gaussians at the end.")
    num_dynamic: int = Field(ge=0, description="Dynamic Gaussians at the end.")
    num_bases: int = Field(ge=1, description="Motion bases K.")
    canonical_t: int = Field(ge=0, description="Canonical frame of the dynamic Gaussians.")
    initial_train_psnr: float = Field(description="Mean PSNR (dB) on every 4th training frame at initialisation.")
    final_train_psnr: float = Field(description="The same after the fit.")
    final_losses: dict[str, float] = Field(description="Mean of each loss term over the last 20 steps.")
    densify_events: tuple[dict, ...] = Field(description="Clone / split / prune counts per densification.")


class RefineStats(BaseModel):
    model_config = _FROZEN
    strategic: bool = Field(description="True: the prior supervises only M_refine; False: every pixel (ablation).")
    num_prior_views: int = Field(ge=0, description="Trajectory views supervised by the refined prior videos.")
    num_seeded: int = Field(ge=0, description="Static Gaussians seeded at invisible pixels from the prior videos.")
    num_culled_seeds: int = Field(0, ge=0, description="Seeds dropped because an input frame sees where they are.")
    invisible_fraction: float = Field(ge=0, le=1, description="Pixels the warp left empty, over all prior views.")
    unreliable_fraction: float = Field(ge=0, le=1, description="Pixels with SSIM(render, warp) below epsilon.")
    supervised_fraction: float = Field(ge=0, le=1, description="Pixels the prior supervises (M_refine).")
    guarded_fraction: float | None = Field(None, ge=0, le=1, description="Gaussians the covisible guard keeps "
                                                                         "from the prior (None: no guard).")


class GaussianSceneArtifact(BaseModel):
    """A fitted 4D Gaussian scene: the checkpoint, its loss curves and statistics."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    checkpoint: ArtifactRef = Field(description="NPZ of every parameter (GaussianScene.arrays(); no pickle).")
    losses: ArtifactRef = Field(description="JSON {steps, losses: {term: [...]}} of the optimisation.")
    figures: dict[str, ArtifactRef] = Field(description="PNG figures: loss_curve.")
    stats: FitStats
    refine: RefineStats | None = Field(None, description="Strategic supervision (the refine stage only).")

    def refs(self) -> list[ArtifactRef]:
        return [self.checkpoint, self.losses, *self.figures.values()]


#: ``RenderArtifact.predictions``' key of the refined views over the panorama background.
BACKGROUND_KEY = "refined_background"


class RenderArtifact(BaseModel):
    """Renders of the 4D scene: evaluation views, trajectory videos, exports and speed."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    predictions: dict[str, dict[str, ArtifactRef]] = Field(
        description="Method -> split -> npy uint8 [N, H, W, 3] of the evaluation views: fit and refined alone "
                    "(black where no Gaussian covers a pixel, as the paper renders), refined_background over the "
                    "panorama background (when it is on).")
    trajectory_videos: tuple[ArtifactRef, ...] = Field(description="MP4 of each trajectory, refined scene.")
    splat_ply: ArtifactRef = Field(description="3DGS PLY of the refined scene at the canonical frame.")
    motion: ArtifactRef = Field(description="NPZ: the whole scene (canonical Gaussians, motion bases, logits).")
    frame_plys: dict[str, ArtifactRef] = Field(description="3DGS PLY of the scene at chosen frames (frame index).")
    background: ArtifactRef | None = Field(None, description="npy uint8 [h, w, 3]: the inpainted panorama the renders "
                                                             "show where no Gaussian covers a pixel (None: off).")
    render_fps: float = Field(ge=0, description="Frames per second rendering the evaluation views (no grad).")
    seconds: float = Field(ge=0, description="Wall time of the stage.")

    def refs(self) -> list[ArtifactRef]:
        preds = [r for per_split in self.predictions.values() for r in per_split.values()]
        return (preds + list(self.trajectory_videos) + [self.splat_ply, self.motion, *self.frame_plys.values()]
                + ([self.background] if self.background is not None else []))
