"""Manifest of the generative-prior stage (paper, Sec. 3.3)."""

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class RefinedTrajectory(BaseModel):
    """One trajectory's refined video V' (the prior's output)."""

    model_config = _FROZEN
    index: int = Field(ge=0, description="Trajectory index m - 1, as in the trajectory artifact.")
    rgb: ArtifactRef = Field(description="npy uint8 [L, H, W, 3]: the refined video.")
    video: ArtifactRef = Field(description="Lossless FFV1 (.mkv) of the refined video.")
    preview: ArtifactRef = Field(description="MP4 preview: warped (invalid black) beside refined.")


class PriorArtifact(BaseModel):
    """The refined videos of every trajectory."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    backend: str = Field(description="Prior backend that produced the videos.")
    trajectories: tuple[RefinedTrajectory, ...] = Field(description="One refined video per trajectory.")
    seconds: float = Field(ge=0, description="Wall time of the stage.")

    def refs(self) -> list[ArtifactRef]:
        return [r for t in self.trajectories for r in (t.rgb, t.video, t.preview)]
