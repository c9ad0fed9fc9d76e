"""Stage 2, estimate: poses, intrinsics and dynamic masks the dataset does not ship."""

from prefect import task

from pastel_core.artifacts.models import SceneArtifact
from pastel_core.estimate.stage import EstimateConfig, estimate_stage
from pastel_core.evaluate.holdout import HoldoutConfig
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from tasks.caching import stage_cache_policy
from tasks.progress import StageProgress
from tasks.slots import stage_body


@task(name="estimate", cache_policy=stage_cache_policy("estimate"), persist_result=True, result_serializer="json")
def estimate(scene: SceneArtifact, cfg: EstimateConfig, holdout_cfg: HoldoutConfig, store: StoreSpec) -> SceneArtifact:
    """The scene completed with estimated cameras and dynamic masks (unchanged when it needs none), and the
    frames the holdout protocol keeps out of training in their own split."""
    with stage_body():
        return estimate_stage(scene, cfg, holdout_cfg, ArtifactStore(store),
                              StageProgress("estimate", scene.source.name))
