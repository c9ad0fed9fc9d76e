"""Stage 3, panorama: the training frames aligned in one equirectangular panorama."""

from prefect import task

from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
from tasks.caching import stage_cache_policy
from tasks.slots import stage_body


@task(name="panorama", cache_policy=stage_cache_policy("panorama"), persist_result=True, result_serializer="json")
def panorama(scene: SceneArtifact, cfg: PanoramaConfig, store: StoreSpec) -> PanoramaArtifact:
    """Spherical centre, equirectangular projection, frame counts and M_t hulls."""
    with stage_body():
        return panorama_stage(scene, cfg, ArtifactStore(store))
