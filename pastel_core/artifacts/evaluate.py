"""Manifest of the evaluation stage (DyCheck protocol and its peers)."""

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class FrameScore(BaseModel):
    """One evaluation frame's metrics."""

    model_config = _FROZEN
    item_id: str = Field(description="Dataset frame name.")
    time_id: int = Field(description="Time index t.")
    camera_id: int = Field(description="Evaluation camera.")
    metrics: dict[str, float | None] = Field(description="Metric name -> value; None = undefined or unavailable.")
    error_map: ArtifactRef = Field(description="PNG: |prediction - ground truth|, mean over RGB, turbo colour map.")


class SplitScore(BaseModel):
    """The metrics of one evaluation split (val: covisibility-masked; beyond: the regions no frame saw)."""

    model_config = _FROZEN
    method: str = Field(description="What produced the predictions (pastel, fit only, warp + prior).")
    split: str = Field(description="Split name: val or beyond.")
    width: int = Field(gt=0, description="Evaluated width in pixels.")
    height: int = Field(gt=0, description="Evaluated height in pixels.")
    frames: tuple[FrameScore, ...] = Field(description="Per-frame metrics, in split order.")
    mean: dict[str, float | None] = Field(description="Mean of each metric over the frames where it is defined.")
    predictions: ArtifactRef = Field(description="npy uint8 [N, H, W, 3]: the scored predictions.")


class EvaluatedAs(BaseModel):
    """How a run's headline metrics were measured: what a comparison with published numbers must match."""

    model_config = _FROZEN
    protocol: str = Field(description="Evaluation protocol (dycheck, kubric4d, nvidia, holdout, ...).")
    split: str = Field(description="The split of the headline metrics (val, or beyond or holdout without one).")
    width: int = Field(gt=0, description="Evaluated width in pixels.")
    height: int = Field(gt=0, description="Evaluated height in pixels.")


class EvaluationArtifact(BaseModel):
    """Metrics of a scene's evaluation views under one protocol."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    protocol: str = Field(description="Protocol name: dycheck, som or cognvs.")
    protocol_description: str = Field(description="What the protocol computes.")
    primary: str = Field(description="The method whose val scores are mean_metrics_dict.json (pastel when the "
                                     "4D scene renders).")
    splits: tuple[SplitScore, ...] = Field(description="One entry per (method, split).")
    mean_metrics: ArtifactRef | None = Field(
        None, description="JSON mean_metrics_dict.json of the primary method's val split, with DyCheck's keys.")
    lpips_unavailable: str | None = Field(None, description="Why LPIPS is missing (None: it was computed).")
    table_markdown: str = Field(description="The metric table, as in the paper's Table 1.")
    seconds: float = Field(ge=0, description="Wall time of the stage.")

    def evaluated_as(self) -> EvaluatedAs | None:
        """The primary method's headline split (val when scored) and its size; None when nothing was scored."""
        own = [s for s in self.splits if s.method == self.primary]
        first = next((s for s in own if s.split == "val"), own[0] if own else None)
        return None if first is None else EvaluatedAs(protocol=self.protocol, split=first.split, width=first.width,
                                                      height=first.height)

    def refs(self) -> list[ArtifactRef]:
        frames = [f.error_map for s in self.splits for f in s.frames]
        return frames + [s.predictions for s in self.splits] + ([self.mean_metrics] if self.mean_metrics else [])
