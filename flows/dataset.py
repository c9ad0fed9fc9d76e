"""``reconstruct_dataset``: every scene of a dataset root through
``reconstruct_scene``, a few at a time, with the heavy stages bounded by a
Prefect global concurrency limit (``flows/limits.py``). A failing scene is reported and the others
go on; the job ends Completed with a summary (``OUT/summary.json``, ``summary.md``
and a table artifact) and one ``pastel.scene.failed`` event per failed scene
(``flows/events.py``). Running the same job again recomputes only what is
missing or failed: every completed stage is a cache hit.
"""

import datetime as dt
import json
import time
from pathlib import Path

from prefect import flow, get_run_logger, task
from prefect.artifacts import (
    create_markdown_artifact,
    create_progress_artifact,
    create_table_artifact,
    update_progress_artifact,
)
from prefect.cache_policies import NO_CACHE
from prefect.futures import wait

from flows.events import emit_scene_failures
from flows.limits import heavy_limit as heavy_limit_of
from flows.reconstruct import reconstruct_scene
from flows.runner import one_line, publish_page
from flows.task_runners import task_runner
from pastel_core.artifacts.jobs import DatasetSummary, SceneOutcome
from pastel_core.artifacts.report import RunReport
from pastel_core.fileio.atomic import atomic_write_text
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.dataset import (
    DatasetJobConfig,
    confined_scene,
    discover_scenes,
    mean_over_scenes,
    outcome_from_report,
    select_scenes,
    summary_markdown,
    summary_rows,
)
from pastel_core.params import ReconstructParams
from pastel_core.report.dataset import write_dataset_report
from pastel_core.scenes.source import NOT_UTF8, printable_path
from tasks.publish import artifact_key
from tasks.retries import SCENE_RETRIES, transient_failure


@task(name="scene", cache_policy=NO_CACHE, task_run_name="scene-{scene.name}", retries=SCENE_RETRIES,
      retry_delay_seconds=30, retry_condition_fn=transient_failure)
def scene_job(scene: Path, root: Path, out: Path, store: StoreSpec, params: ReconstructParams,
              heavy_limit: str, until: str | None = None) -> RunReport:
    """One scene's ``reconstruct_scene`` (a subflow: its own run in the UI), if it lies inside ``root``."""
    return reconstruct_scene(scene=confined_scene(scene, root), out=out, store=store, params=params,
                             heavy_limit=heavy_limit, until=until)


def _fresh_report(path: Path, since: float) -> RunReport | None:
    """The scene's report.json if this job wrote it (an older one says nothing about this run)."""
    try:
        if path.stat().st_mtime < since:
            return None
        return RunReport.model_validate_json(path.read_text())
    except (OSError, ValueError):
        return None


@flow(name="reconstruct-dataset", flow_run_name="dataset-{root.name}", validate_parameters=True, retries=1,
      retry_delay_seconds=60)
def reconstruct_dataset(
    root: Path, out: Path, store: StoreSpec,
    params: ReconstructParams = ReconstructParams(),  # noqa: B008
    job: DatasetJobConfig = DatasetJobConfig(),  # noqa: B008
) -> DatasetSummary:
    """Every scene of ``root``; run folders ``out/<scene>/``, the summary in ``out/summary.{json,md}``."""
    logger = get_run_logger()
    started, started_at = time.time(), dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    scenes = select_scenes(discover_scenes(root), job.only, Path(root))
    logger.info("dataset %s: %d scenes, %d at once on the %s runner", root, len(scenes), job.scenes_at_once,
                job.runner)
    named = [s for s in scenes if printable_path(s) == str(s)]  # a non-UTF-8 name cannot reach Prefect's API
    with heavy_limit_of(job.heavy_limit, job.heavy_at_once) as limit, task_runner(job) as runner:
        futures = {s: runner.submit(scene_job, {"scene": s, "root": Path(root), "out": Path(out) / s.name,
                                                "store": store, "params": params, "heavy_limit": limit,
                                                "until": job.until})
                   for s in named}
        _follow(list(futures.values()), Path(root).name, logger)
    outcomes: list[SceneOutcome] = []
    for scene in scenes:
        if scene not in futures:
            shown = Path(printable_path(scene))
            outcomes.append(outcome_from_report(None, shown, Path(out) / shown.name, 0.0, f"{shown}: {NOT_UTF8}"))
            logger.warning("scene %s failed: %s", shown.name, outcomes[-1].error)
            continue
        future, run_dir = futures[scene], Path(out) / scene.name
        result = future.state.result(raise_on_failure=False)
        report = result if isinstance(result, RunReport) else _fresh_report(run_dir / "report.json", started)
        error = None if isinstance(result, RunReport) else one_line(result)
        outcomes.append(outcome_from_report(report, scene, run_dir, time.time() - started, error))
        if outcomes[-1].status.value == "failed":
            logger.warning("scene %s failed: %s", scene.name, outcomes[-1].error)
    summary = DatasetSummary(root=str(Path(root).resolve()), started_at=started_at, seconds=time.time() - started,
                             scenes=tuple(outcomes), mean_metrics=mean_over_scenes(outcomes))
    _publish(summary, Path(out), store.results_url)
    emit_scene_failures(summary)  # the run ends Completed with its partial results; automations see these
    return summary


def _follow(futures: list, name: str, logger, every_s: float = 5.0) -> None:
    """Wait for every scene, with the job's progress in the UI: a progress artifact at the fraction of scenes
    finished and a log line whenever more have. Polls each scene's state (every runner's futures answer it),
    from a quarter second up to ``every_s`` apart, then waits for them all without a timeout, which is what
    gives each future its final state with its result (an interrupted wait leaves a Dask or Ray future with
    only the API's state, which has none)."""
    progress = create_progress_artifact(0.0, key=artifact_key("dataset", name, "progress"),
                                        description=f"scenes of dataset {name} finished")
    finished, pause = 0, 0.25
    while finished < len(futures):
        now = sum(1 for f in futures if f.state.is_final())
        if now != finished:
            finished = now
            update_progress_artifact(progress, 100.0 * finished / len(futures))
            logger.info("dataset %s: %d of %d scenes finished", name, finished, len(futures))
        if finished < len(futures):
            time.sleep(pause)
            pause = min(2 * pause, every_s)  # a short job is not kept waiting; a long one is polled every few s
    if not futures:
        update_progress_artifact(progress, 100.0)
    wait(futures)


def _publish(summary: DatasetSummary, out: Path, results_url: str | None) -> None:
    atomic_write_text(out / "summary.json", json.dumps(summary.model_dump(mode="json"), indent=2, sort_keys=True))
    markdown = summary_markdown(summary)
    atomic_write_text(out / "summary.md", markdown)
    name = Path(summary.root).name
    create_table_artifact(table=summary_rows(summary), key=artifact_key("dataset", name, "summary"),
                          description=f"dataset job {summary.root}: "
                                      f"{len(summary.scenes) - len(summary.failed)}/{len(summary.scenes)} completed")
    create_markdown_artifact(markdown=markdown, key=artifact_key("dataset", name, "report"),
                             description=f"dataset job {summary.root}")
    publish_page(lambda: write_dataset_report(out, summary), f"dataset job {summary.root}",
                 artifact_key("dataset", name, "page"), results_url)
