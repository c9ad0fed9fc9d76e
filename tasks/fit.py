"""Stage 6a, fit: the 4D Gaussian scene fitted to the input frames."""

from prefect import task

from pastel_core.artifacts.gaussians import GaussianSceneArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.expand.stage import ExpandConfig
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.gaussians.fit import FitConfig
from pastel_core.gaussians.stage import fit_stage
from tasks.caching import stage_cache_policy
from tasks.progress import StageProgress
from tasks.slots import stage_body


@task(name="fit", cache_policy=stage_cache_policy("fit"), persist_result=True, result_serializer="json")
def fit(scene: SceneArtifact, cfg: FitConfig, expand_cfg: ExpandConfig, store: StoreSpec) -> GaussianSceneArtifact:
    """Checkpoint, loss curves and statistics of the fit."""
    with stage_body(heavy=True):
        return fit_stage(scene, cfg, expand_cfg, ArtifactStore(store), StageProgress("fit", scene.source.name))
