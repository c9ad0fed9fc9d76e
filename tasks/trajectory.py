"""Stage 4, trajectory: M novel-view trajectories planned in panorama space."""

from prefect import task

from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.trajectory.config import TrajectoryConfig
from pastel_core.trajectory.stage import trajectory_stage
from tasks.caching import stage_cache_policy
from tasks.publish import publish_figures
from tasks.slots import stage_body


@task(name="trajectory", cache_policy=stage_cache_policy("trajectory"), persist_result=True,
      result_serializer="json")
def trajectory(scene: SceneArtifact, panorama: PanoramaArtifact, cfg: TrajectoryConfig,
               store: StoreSpec) -> TrajectoryArtifact:
    """Start cameras, novel cameras, SLERP trajectories, coverage and figures."""
    artifact_store = ArtifactStore(store)
    with stage_body():
        plan = trajectory_stage(scene, panorama, cfg, artifact_store)
    publish_figures("trajectory", scene.source.name, plan.figures, artifact_store)
    return plan
