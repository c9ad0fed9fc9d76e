"""Stage tasks retry what a rerun fixes (an OSError from storage) and never a scene's own error; the scene
task of a dataset job and the deployed flows retry too."""

import pytest
from prefect import flow, task

from flows.benchmark import benchmark
from flows.dataset import reconstruct_dataset, scene_job
from pastel_core.errors import ArtifactError, ConfigError, SceneError
from pastel_core.fileio.store import StoreSpec
from tasks.caching import bind_to_store
from tasks.retries import is_transient, transient_failure

CALLS: list[str] = []


@task
def flaky_stage(kind: str, store: StoreSpec) -> str:
    CALLS.append(kind)
    if len(CALLS) == 1:
        raise {"oserror": OSError(116, "Stale file handle"), "scene": SceneError("/data/s", "no rgb/ folder"),
               "config": ConfigError("--set: bad")}[kind]
    return f"{kind} done"


@flow
def run_stage(kind: str, store: StoreSpec):
    bound = bind_to_store(flaky_stage, "ingest", store).with_options(retry_delay_seconds=0)
    state = bound(kind, store, return_state=True)
    return state.is_completed(), str(state.result(raise_on_failure=False))


@pytest.mark.parametrize(("kind", "calls", "completed"), [("oserror", 2, True), ("scene", 1, False),
                                                            ("config", 1, False)])
def test_a_transient_error_is_retried_and_a_scene_error_is_not(prefect_harness, tmp_path, kind, calls, completed):
    CALLS.clear()
    done, result = run_stage(kind, StoreSpec(root=tmp_path / "store"))
    assert len(CALLS) == calls and done is completed
    expected = {"oserror": "oserror done", "scene": "/data/s: no rgb/ folder", "config": "--set: bad"}[kind]
    assert result == expected


def test_what_counts_as_transient():
    assert is_transient(OSError("disk")) and is_transient(TimeoutError()) and is_transient(ConnectionResetError())
    assert not is_transient(SceneError("/s", "bad")) and not is_transient(ArtifactError("/a", "altered"))
    assert not is_transient(ValueError("a bug")) and not is_transient(None)


def test_the_scene_task_and_the_deployed_flows_retry():
    assert scene_job.retries >= 1 and scene_job.retry_condition_fn is transient_failure
    assert reconstruct_dataset.retries >= 1 and benchmark.retries >= 1
