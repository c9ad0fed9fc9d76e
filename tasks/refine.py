"""Stage 6b, refine: strategic supervision of the 4D Gaussians by the prior's filled videos."""

from prefect import task

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.gaussians import GaussianSceneArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.fit.config import FitConfig
from pastel_core.refine.stage import RefineConfig, refine_stage
from tasks.caching import stage_cache_policy
from tasks.progress import StageProgress
from tasks.slots import stage_body


@task(name="refine", cache_policy=stage_cache_policy("refine"), persist_result=True, result_serializer="json")
def refine(scene: SceneArtifact, fitted: GaussianSceneArtifact, plan: TrajectoryArtifact, expanded: ExpandArtifact,
           filled: PriorArtifact, cfg: RefineConfig, fit_cfg: FitConfig, store: StoreSpec) -> GaussianSceneArtifact:
    """The refined checkpoint, its loss curves and the mask statistics."""
    with stage_body(heavy=True):
        return refine_stage(scene, fitted, plan, expanded, filled, cfg, fit_cfg, ArtifactStore(store),
                            StageProgress("refine", scene.source.name))
