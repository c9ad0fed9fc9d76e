"""Stage 5a, expand: the merged static cloud, and its warp into every trajectory and evaluation view."""

from prefect import task

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.expand.stage import ExpandConfig, expand_stage
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from tasks.caching import stage_cache_policy
from tasks.slots import stage_body


@task(name="expand", cache_policy=stage_cache_policy("expand"), persist_result=True, result_serializer="json")
def expand(scene: SceneArtifact, plan: TrajectoryArtifact, cfg: ExpandConfig, store: StoreSpec) -> ExpandArtifact:
    """Merged static cloud, every trajectory step's warped view, invisible mask and depth, the warped evaluation
    views."""
    with stage_body():
        return expand_stage(scene, plan, cfg, ArtifactStore(store))
