"""The manifest model of each stage: what ``OUT/stages/<stage>.json`` holds."""

from pydantic import BaseModel

from pastel_core.artifacts.evaluate import EvaluationArtifact
from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.gaussians import GaussianSceneArtifact, RenderArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact

STAGE_MANIFESTS: dict[str, type[BaseModel]] = {
    "ingest": SceneArtifact, "estimate": SceneArtifact, "panorama": PanoramaArtifact,
    "trajectory": TrajectoryArtifact, "expand": ExpandArtifact, "prior": PriorArtifact,
    "fit": GaussianSceneArtifact, "refine": GaussianSceneArtifact, "render": RenderArtifact,
    "evaluate": EvaluationArtifact,
}
