"""Run stages inside a flow: bind each task to the store, time it, detect
cache hits, re-run a stage whose cached manifest points to damaged files, and
record everything for ``report.json``."""

import datetime as dt
import hashlib
import inspect
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from prefect import Task, get_run_logger
from prefect.artifacts import create_link_artifact
from prefect.transactions import CommitMode, transaction
from pydantic import BaseModel

import pastel_core
from flows.remote_report import publish_report
from pastel_core.artifacts.evaluate import EvaluatedAs, EvaluationArtifact
from pastel_core.artifacts.gaussians import RenderArtifact
from pastel_core.artifacts.models import CameraCheck, SceneArtifact
from pastel_core.artifacts.report import RunReport, StageRecord, StageStatus
from pastel_core.exports.folder import export_results
from pastel_core.fileio.atomic import atomic_write_bytes, atomic_write_text
from pastel_core.fileio.locks import exclusive
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.jobs.dataset import headline_metrics
from pastel_core.report.render import slug
from pastel_core.report.scene import write_scene_report
from pastel_core.scenes.camera_export import export_cameras
from pastel_core.stages import stage_code_version
from tasks.caching import bind_to_store, follow_moved_store, stage_cache_policy
from tasks.publish import artifact_key
from tasks.slots import stage_times


def _refs(manifest: BaseModel) -> list:
    refs = getattr(manifest, "refs", None)
    return refs() if callable(refs) else []


class StopAfterStage(Exception):  # noqa: N818  (not an error: the run was asked to stop there)
    """Raised by ``StageRunner.run`` after the stage a run was asked to stop at (``until``)."""


def one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


class StageRunner:
    """Runs a scene's stages in order and writes the run folder."""

    def __init__(self, store: StoreSpec, out_dir: Path, heavy_limit: str | None = None,
                 until: str | None = None) -> None:
        self.store_spec = store
        self.heavy_limit = heavy_limit
        self.until = until
        self.exports: dict[str, str] = {}
        self.camera_check: CameraCheck | None = None
        self.evaluated_as: EvaluatedAs | None = None
        self.metrics: dict[str, float | None] = {}
        self.store = ArtifactStore(store)
        self.out_dir = Path(out_dir)
        self.records: list[StageRecord] = []
        self.started = time.perf_counter()
        self.started_at = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")

    def run(self, stage: str, task: Task, *args: Any, then: Callable[[Any], None] | None = None) -> Any:
        """Run one stage task; returns its manifest or raises its error. ``then(manifest)`` runs after it,
        also when the run stops there (``until``)."""
        logger = get_run_logger()
        start = time.perf_counter()
        with stage_times(self.heavy_limit) as times:
            try:
                manifest, cache_hit = self._run_task(stage, task, args)
            except Exception as exc:
                self.records.append(StageRecord(
                    name=stage, status=StageStatus.FAILED, seconds=time.perf_counter() - start, cache_hit=False,
                    code_version=stage_code_version(stage), error=one_line(exc), queued_seconds=sum(times.waits),
                    compute_seconds=sum(times.compute), peak_rss_gib=times.peak_rss_gib()))
                raise
        self._copy_figures(stage, manifest)
        rel = f"stages/{stage}.json"
        atomic_write_text(self.out_dir / rel, json.dumps(manifest.model_dump(mode="json"), indent=2, sort_keys=True))
        self.records.append(StageRecord(
            name=stage, status=StageStatus.CACHED if cache_hit else StageStatus.COMPLETED,
            seconds=time.perf_counter() - start, cache_hit=cache_hit, manifest=rel,
            code_version=stage_code_version(stage), queued_seconds=sum(times.waits),
            compute_seconds=sum(times.compute), peak_rss_gib=times.peak_rss_gib()))
        logger.info("stage %s: %s in %.2f s", stage, "cached" if cache_hit else "completed",
                    time.perf_counter() - start)
        if then is not None:
            then(manifest)
        if stage == self.until:
            logger.info("stopping after stage %s, as asked", stage)
            raise StopAfterStage(stage)
        return manifest

    def publish_cameras(self, scene: SceneArtifact) -> None:
        """The cameras' self-check into the report (a warning when they are not to be trusted, also when the
        estimate stage was cached), and ``OUT/exports/``: the cameras for other tools
        (``pastel_core.scenes.camera_export``). A failed export is a warning: the reconstruction does not
        need it."""
        self.camera_check = scene.camera_check
        if scene.camera_check is not None and not scene.camera_check.trusted:
            get_run_logger().warning("scene %s: cameras %s", scene.source.name, scene.camera_check.summary)
        try:
            written = export_cameras(scene, self.store, self.out_dir / "exports")
        except Exception as exc:  # noqa: BLE001
            get_run_logger().warning("cameras not exported: %s", one_line(exc))
            return
        self.exports = {kind: f"exports/{getattr(written, kind)}" for kind in ("transforms", "colmap", "images")}

    def publish_results(self, scene: SceneArtifact, rendered: RenderArtifact,
                        scores: EvaluationArtifact | None) -> None:
        """``OUT/exports/``: the 4D scene, its renders in DyCheck's layout and the videos for other tools
        (``pastel_core.exports.folder``). A failed export is a warning: every result stays in the store, and
        ``pastel export`` writes them again."""
        try:
            written = export_results(self.out_dir / "exports", scene, rendered, scores, self.store)
        except Exception as exc:  # noqa: BLE001
            get_run_logger().warning("results not exported: %s", one_line(exc))
            return
        self.exports |= {kind: f"exports/{path}" for kind, path in written.paths().items()}

    def _run_task(self, stage: str, task: Task, args: tuple) -> tuple[Any, bool]:
        """(manifest, cache hit); a cached manifest whose files are damaged is recomputed.

        Runs sharing the store compute a stage with the same inputs once: the first takes the stage's lock
        (``STORE/locks/``), the others wait for it, say so in the log, and then find its cache record.
        """
        names = list(inspect.signature(task.fn).parameters)
        key = stage_cache_policy(stage).compute_key(None, dict(zip(names, args, strict=True)), {})
        lock = self.store.root / "locks" / f"{stage}-{hashlib.sha256(key.encode()).hexdigest()[:32]}.lock"

        def waiting(holder: str) -> None:
            get_run_logger().warning("stage %s: the same computation is running in %s; waiting for it", stage,
                                     holder)

        with exclusive(lock, on_wait=waiting):
            if follow_moved_store(self.store_spec, key):
                get_run_logger().info("stage %s: cache record written where the store used to be; now read "
                                      "from %s", stage, self.store.root)
            return self._run_task_unlocked(stage, task, args)

    def _run_task_unlocked(self, stage: str, task: Task, args: tuple) -> tuple[Any, bool]:
        state = self._call(stage, task, args, refresh=False)
        cache_hit = state.name == "Cached"
        manifest = state.result()
        if cache_hit and not all(self.store.is_intact(r) for r in _refs(manifest)):
            get_run_logger().warning("stage %s: cached result points to missing or altered files; re-running", stage)
            state = self._call(stage, task, args, refresh=True)
            cache_hit = False
            manifest = state.result()
        return manifest, cache_hit

    def _call(self, stage: str, task: Task, args: tuple, refresh: bool) -> Any:
        """The stage task's final state, its cache record written before this returns.

        Prefect runs every task in a transaction, and a transaction nested in another (a dataset job's
        scene task holds one around its whole subflow) commits, i.e. writes its cache record, only when
        the outermost one does, at the end of the scene. Until then a run sharing the store that waited
        for this stage's lock would find no record and compute it again, and a job killed mid-scene would
        lose every stage it completed. The enclosing EAGER transaction (no key, no record of its own)
        makes the stage's transaction inherit eager commits.
        """
        with transaction(commit_mode=CommitMode.EAGER):
            return bind_to_store(task, stage, self.store_spec, refresh=refresh)(*args, return_state=True)

    def _copy_figures(self, stage: str, manifest: BaseModel) -> None:
        """The stage's PNG figures, copied into ``OUT/figures/<stage>-<name>.png``."""
        for name, ref in (getattr(manifest, "figures", None) or {}).items():
            atomic_write_bytes(self.out_dir / "figures" / f"{stage}-{name}.png", self.store.get_bytes(ref))

    def export_metrics(self, scores: EvaluationArtifact) -> None:
        """``OUT/metrics.md`` (the table), ``OUT/mean_metrics_dict.json`` and
        ``OUT/error_maps/<method>/<split>/*.png``."""
        self.metrics = headline_metrics(scores)
        self.evaluated_as = scores.evaluated_as()
        atomic_write_text(self.out_dir / "metrics.md", scores.table_markdown + "\n")
        if scores.mean_metrics is not None:
            atomic_write_bytes(self.out_dir / "mean_metrics_dict.json", self.store.get_bytes(scores.mean_metrics))
        for split in scores.splits:
            for frame in split.frames:
                method = slug(split.method)
                atomic_write_bytes(self.out_dir / "error_maps" / method / split.split / f"{frame.item_id}.png",
                                   self.store.get_bytes(frame.error_map))

    def write_report(self, scene: str, scene_root: Path, fingerprint: str | None, params: BaseModel,
                     failed: bool) -> RunReport:
        report = RunReport(
            scene=scene, scene_root=str(scene_root), scene_fingerprint=fingerprint,
            store_root=str(self.store_spec.root), pastel_version=pastel_core.__version__,
            started_at=self.started_at, seconds=time.perf_counter() - self.started,
            status="failed" if failed else "completed", stages=tuple(self.records),
            params=params.model_dump(mode="json"), metrics=self.metrics, until=self.until, exports=self.exports,
            camera_check=self.camera_check, evaluated_as=self.evaluated_as,
        )
        atomic_write_text(self.out_dir / "report.json",
                          json.dumps(report.model_dump(mode="json"), indent=2, sort_keys=True))
        publish_page(lambda: write_scene_report(self.out_dir), f"run report of {scene}", artifact_key("report", scene),
                     self.store_spec.results_url)
        return report


def publish_page(write: Callable[[], Path], what: str, key: str, results_url: str | None = None) -> Path | None:
    """Write an HTML report and publish it as a Prefect link artifact; a report that cannot be written is a
    warning, never a failed run (``report.json`` and every artifact are already written).

    The link is the page's ``file://`` path, which opens on this machine only; with remote result storage
    (``results_url``) the page is published there too and the link is one a browser anywhere opens
    (``flows/remote_report.py``)."""
    logger = get_run_logger()
    try:
        path = write()
    except Exception as exc:  # noqa: BLE001  (the page is for people; the run's results stand without it)
        logger.warning("%s: report.html not written: %s", what, one_line(exc))
        return None
    link = path.as_uri()
    if results_url:
        try:
            link = publish_report(path, results_url, key)
        except Exception as exc:  # noqa: BLE001  (the local page stands; its link is the local one)
            logger.warning("%s: report not published to %s: %s", what, results_url, one_line(exc))
    create_link_artifact(link=link, link_text=path.name, key=key, description=what)
    logger.info("%s: %s", what, path if link.startswith("file:") else f"{path} ({link.split('?')[0]})")
    return path


