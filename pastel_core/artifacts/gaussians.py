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


class GaussianSceneArtifact(BaseModel):
    """A fitted 4D Gaussian scene: the checkpoint, its loss curves and statistics."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    checkpoint: ArtifactRef = Field(description="NPZ of every parameter (GaussianScene.arrays(); no pickle).")
    losses: ArtifactRef = Field(description="JSON {steps, losses: {term: [...]}} of the optimisation.")
    figures: dict[str, ArtifactRef] = Field(description="PNG figures: loss_curve.")
    stats: FitStats

    def refs(self) -> list[ArtifactRef]:
        return [self.checkpoint, self.losses, *self.figures.values()]
