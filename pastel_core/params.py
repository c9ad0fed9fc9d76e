"""``ReconstructParams``: one config per stage, composed for the per-scene job.

Each stage adds its config here as it lands; defaults follow the paper.
"""

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.scenes.ingest import IngestConfig


class ReconstructParams(BaseModel):
    """Parameters of ``reconstruct_scene``, one field per stage."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    ingest: IngestConfig = Field(default_factory=IngestConfig, description="Stage 1: ingest and validate the scene.")
