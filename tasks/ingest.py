"""Stage 1, ingest: a scene folder into validated artifacts."""

from prefect import task

from pastel_core.artifacts.models import SceneArtifact, SceneSource
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from tasks.caching import stage_cache_policy
from tasks.slots import stage_body


@task(name="ingest", cache_policy=stage_cache_policy("ingest"), persist_result=True,
      result_serializer="json")
def ingest(source: SceneSource, cfg: IngestConfig, store: StoreSpec) -> SceneArtifact:
    """Validate the scene and store it as arrays in pastel's conventions."""
    with stage_body():
        return ingest_stage(source, cfg, ArtifactStore(store))
