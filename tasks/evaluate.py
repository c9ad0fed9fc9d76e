"""Stage 7, evaluate: the scene's evaluation views scored under a named protocol."""

from prefect import task
from prefect.artifacts import create_markdown_artifact
from prefect.context import TaskRunContext

from pastel_core.artifacts.evaluate import EvaluationArtifact
from pastel_core.artifacts.gaussians import RenderArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.evaluate.stage import EvaluateConfig, evaluate_stage
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from tasks.caching import stage_cache_policy
from tasks.publish import artifact_key
from tasks.slots import stage_body


@task(name="evaluate", cache_policy=stage_cache_policy("evaluate"), persist_result=True, result_serializer="json")
def evaluate(scene: SceneArtifact, rendered: RenderArtifact | None, filled: PriorArtifact | None, cfg: EvaluateConfig,
             store: StoreSpec) -> EvaluationArtifact:
    """Per-frame metrics, error maps, mean_metrics_dict.json; the table as a Prefect markdown artifact."""
    with stage_body():
        result = evaluate_stage(scene, rendered, filled, cfg, ArtifactStore(store))
    if TaskRunContext.get() is not None:
        create_markdown_artifact(markdown=result.table_markdown, key=artifact_key("metrics", scene.source.name),
                                 description=f"{cfg.protocol} metrics of {scene.source.name}")
    return result
