"""Stage 5a, expand: trajectory-aligned warped videos (I_static U I_moving)."""

from prefect import task

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.expand.stage import ExpandConfig, expand_views_stage
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from tasks.caching import stage_cache_policy
from tasks.slots import stage_body


@task(name="expand", cache_policy=stage_cache_policy("expand"), persist_result=True, result_serializer="json")
def expand(scene: SceneArtifact, plan: TrajectoryArtifact, cfg: ExpandConfig, store: StoreSpec) -> ExpandArtifact:
    """Merged static cloud, then every trajectory step's warped view, invisible mask and depth."""
    with stage_body():
        return expand_views_stage(scene, plan, cfg, ArtifactStore(store))
