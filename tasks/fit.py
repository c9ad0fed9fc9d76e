"""Stage 6a, fit: the 4D Gaussian scene fitted to the input frames."""

from prefect import task

from pastel_core.artifacts.expand import StaticCloudArtifact
from pastel_core.artifacts.gaussians import GaussianSceneArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.fit.stage import FitConfig, fit_stage
from tasks.caching import stage_cache_policy
from tasks.progress import StageProgress
from tasks.slots import stage_body


@task(name="fit", cache_policy=stage_cache_policy("fit"), persist_result=True, result_serializer="json")
def fit(scene: SceneArtifact, cloud: StaticCloudArtifact, cfg: FitConfig, store: StoreSpec) -> GaussianSceneArtifact:
    """Checkpoint, loss curves and statistics of the fit."""
    with stage_body(heavy=True):
        return fit_stage(scene, cloud, cfg, ArtifactStore(store), StageProgress("fit", scene.source.name))
