"""``ReconstructParams``: one config per stage, composed for the per-scene job.

Each stage adds its config here as it lands; defaults follow the paper.
"""

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.evaluate.stage import EvaluateConfig
from pastel_core.expand.stage import ExpandConfig
from pastel_core.gaussians.fit import FitConfig
from pastel_core.gaussians.outputs import RenderConfig
from pastel_core.gaussians.refine import RefineConfig
from pastel_core.panorama.stage import PanoramaConfig
from pastel_core.prior.stage import PriorConfig
from pastel_core.scenes.ingest import IngestConfig
from pastel_core.trajectory.config import TrajectoryConfig


class ReconstructParams(BaseModel):
    """Parameters of ``reconstruct_scene``, one field per stage."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    ingest: IngestConfig = Field(default_factory=IngestConfig, description="Stage 1: ingest and validate the scene.")
    panorama: PanoramaConfig = Field(default_factory=PanoramaConfig, description="Stage 3: panoramic alignment.")
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig, description="Stage 4: trajectories.")
    expand: ExpandConfig = Field(default_factory=ExpandConfig, description="Stage 5a: comprehensive view expansion.")
    prior: PriorConfig = Field(default_factory=PriorConfig, description="Stage 5b: generative prior.")
    fit: FitConfig = Field(default_factory=FitConfig, description="Stage 6a: fit the 4D Gaussians to the input.")
    refine: RefineConfig = Field(default_factory=RefineConfig, description="Stage 6b: strategic supervision.")
    render: RenderConfig = Field(default_factory=RenderConfig, description="Stage 6c: renders and exports.")
    evaluate: EvaluateConfig = Field(default_factory=EvaluateConfig, description="Stage 7: evaluation protocol.")
