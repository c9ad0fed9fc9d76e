"""Manifest of the generative-prior stage (paper, Sec. 3.3)."""

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class FilledTrajectory(BaseModel):
    """One trajectory's video V' as the prior filled it."""

    model_config = _FROZEN
    index: int = Field(ge=0, description="Trajectory index m - 1, as in the trajectory artifact.")
    rgb: ArtifactRef = Field(description="npy uint8 [L, H, W, 3]: the filled video.")
    video: ArtifactRef = Field(description="Lossless FFV1 (.mkv) of the filled video.")
    preview: ArtifactRef = Field(description="MP4 preview: warped (invalid black) beside filled.")


class PriorArtifact(BaseModel):
    """The prior's fill of every trajectory's warped video and of every warped evaluation split."""

    model_config = _FROZEN
    schema_version: Literal[2] = 2
    backend: str = Field(description="Prior backend that produced the videos.")
    trajectories: tuple[FilledTrajectory, ...] = Field(description="One filled video per trajectory.")
    evaluation: dict[str, ArtifactRef] = Field(
        description="npy uint8 [N, H, W, 3] per evaluation split, in split order: the warped views filled, each "
                    "evaluation camera's frames one video (the warp + prior predictions).")
    seconds: float = Field(ge=0, description="Wall time of the stage.")

    def refs(self) -> list[ArtifactRef]:
        return [r for t in self.trajectories for r in (t.rgb, t.video, t.preview)] + list(self.evaluation.values())
