"""Stage 6c, render: evaluation views, trajectory videos, 3DGS PLY export, rendering speed."""

from prefect import task

from pastel_core.artifacts.gaussians import GaussianSceneArtifact, RenderArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.render.stage import RenderConfig, render_stage
from tasks.caching import stage_cache_policy
from tasks.slots import stage_body


@task(name="render", cache_policy=stage_cache_policy("render"), persist_result=True, result_serializer="json")
def render(scene: SceneArtifact, fitted: GaussianSceneArtifact, refined: GaussianSceneArtifact,
           plan: TrajectoryArtifact, panorama: PanoramaArtifact, cfg: RenderConfig, store: StoreSpec) -> RenderArtifact:
    """Renders of the fitted and refined scene, and its exports."""
    with stage_body(heavy=True):
        return render_stage(scene, fitted, refined, plan, panorama, cfg, ArtifactStore(store))
