"""Stage 5b, prior: the warped videos filled by a generative prior (the invisible pixels)."""

from prefect import task

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.prior.stage import PriorConfig, prior_stage
from tasks.caching import stage_cache_policy
from tasks.slots import stage_body


@task(name="prior", cache_policy=stage_cache_policy("prior"), persist_result=True, result_serializer="json")
def prior(scene: SceneArtifact, panorama: PanoramaArtifact, plan: TrajectoryArtifact, expanded: ExpandArtifact,
          cfg: PriorConfig, store: StoreSpec) -> PriorArtifact:
    """Every trajectory's filled video and its preview, and the filled evaluation views."""
    with stage_body(heavy=True):
        return prior_stage(scene, panorama, plan, expanded, cfg, ArtifactStore(store))
