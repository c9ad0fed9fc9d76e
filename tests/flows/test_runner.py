"""StageRunner inside a dataset job's shape (a flow, a task per scene, the scene's subflow): a stage's cache
record is in the store as soon as the stage returns, not when the scene's task ends. Otherwise a run that
waited for the stage's lock recomputes it, and a job killed mid-scene loses what it completed."""

from pathlib import Path

from prefect import flow, task
from prefect.cache_policies import NO_CACHE

from flows.runner import StageRunner
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.presets import preset_params
from pastel_core.scenes.source import describe_scene
from tasks.ingest import ingest


def _records(store: Path) -> list[Path]:
    return sorted((store / "prefect" / "cache-keys").glob("*"))


@flow
def _scene_flow(scene: Path, out: Path, store: StoreSpec) -> int:
    StageRunner(store, out).run("ingest", ingest, describe_scene(scene), preset_params("smoke").ingest, store)
    return len(_records(Path(store.root)))


@task(cache_policy=NO_CACHE)
def _scene_task(scene: Path, out: Path, store: StoreSpec) -> int:
    return _scene_flow(scene, out, store)


@flow
def _job(scene: Path, out: Path, store: StoreSpec) -> int:
    return _scene_task(scene, out, store)


def test_a_stage_commits_its_cache_record_before_the_scene_task_ends(tiny_scene, tmp_path, prefect_harness):
    store = StoreSpec(root=tmp_path / "store")
    assert _job(tiny_scene, tmp_path / "out", store) == 1
    assert len(_records(tmp_path / "store")) == 1
