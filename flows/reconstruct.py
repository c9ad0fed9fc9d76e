"""``reconstruct_scene``: the per-scene flow, read like the paper's pipeline.

It runs every stage of ``pastel_core.stages.STAGES``, in that order (``tests/test_stages.py``),
each through ``StageRunner`` (cached, resumable), and writes the run's report, also when a stage fails.
``evaluate`` scores the refined 4D scene ("pastel"), the fitted one without the prior, and the warp + prior
predictions.
"""

from pathlib import Path

from prefect import flow

from flows.limits import heavy_limit as heavy_limit_of
from flows.runner import StageRunner, StopAfterStage
from pastel_core.artifacts.report import RunReport
from pastel_core.evaluate.holdout import holdout_config
from pastel_core.fileio.atomic import atomic_write_text
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.dataset import HEAVY_LIMIT
from pastel_core.params import ReconstructParams, params_yaml
from pastel_core.scenes.source import describe_scene
from pastel_core.stages import STAGES, require_stage
from tasks.estimate import estimate
from tasks.evaluate import evaluate
from tasks.expand import expand
from tasks.fit import fit
from tasks.ingest import ingest
from tasks.panorama import panorama
from tasks.prior import prior
from tasks.refine import refine
from tasks.render import render
from tasks.trajectory import trajectory


@flow(name="reconstruct-scene", flow_run_name="scene-{scene.name}", validate_parameters=True)
def reconstruct_scene(
    scene: Path, out: Path, store: StoreSpec, params: ReconstructParams = ReconstructParams(),  # noqa: B008
    heavy_limit: str | None = HEAVY_LIMIT, until: str | None = None,
) -> RunReport:
    """Reconstruct one scene; writes ``out/params.yaml`` (every parameter, resolved: ``--config`` repeats the
    run with it), ``out/report.json``, ``out/stages/*.json`` and, once the estimate stage
    has run, the cameras in ``out/exports/`` (after the evaluate stage, the results too).

    ``heavy_limit``: the Prefect global concurrency limit the heavy stages take a slot of (``flows/limits.py``:
    the one every pastel flow of a shared server takes, or a dataset job's).
    ``until``: the last stage to run (one of ``pastel_core.stages.STAGES``); the report covers the stages up
    to it.
    """
    with heavy_limit_of(heavy_limit) as limit:
        return _reconstruct(scene, out, store, params, limit, until)


def _reconstruct(scene: Path, out: Path, store: StoreSpec, params: ReconstructParams, limit: str,
                 until: str | None) -> RunReport:
    runner = StageRunner(store, out, limit, None if require_stage(until) == list(STAGES)[-1] else until)
    atomic_write_text(Path(out) / "params.yaml", params_yaml(params))
    source = None
    try:
        source = describe_scene(scene)
        ingested = runner.run("ingest", ingest, source, params.ingest, store)
        held_out = holdout_config(params.evaluate.protocol, params.evaluate.holdout_every, ingested)
        scene_artifact = runner.run("estimate", estimate, ingested, params.estimate, held_out, store,
                                    then=runner.publish_cameras)
        pano = runner.run("panorama", panorama, scene_artifact,
                          params.panorama.for_directions(params.trajectory.num_directions), store)
        plan = runner.run("trajectory", trajectory, scene_artifact, pano, params.trajectory, store)
        expanded = runner.run("expand", expand, scene_artifact, plan, params.expand, store)
        filled = runner.run("prior", prior, scene_artifact, pano, plan, expanded, params.prior, store)
        fitted = runner.run("fit", fit, scene_artifact, expanded.static_cloud, params.fit, store)
        refined = runner.run("refine", refine, scene_artifact, fitted, plan, expanded, filled, params.refine,
                             params.fit, store)
        rendered = runner.run("render", render, scene_artifact, fitted, refined, plan, pano, params.render, store)
        scores = runner.run("evaluate", evaluate, scene_artifact, rendered, filled, params.evaluate, store)
        runner.export_metrics(scores)
        runner.publish_results(scene_artifact, rendered, scores)
    except StopAfterStage:
        pass
    except Exception:
        runner.write_report(Path(scene).name, Path(scene).resolve(),
                            source.fingerprint if source else None, params, failed=True)
        raise
    return runner.write_report(source.name, Path(source.root), source.fingerprint, params, failed=False)
