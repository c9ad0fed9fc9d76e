"""A dataset job with a failed scene ends Completed, with its progress at 100% and one ``pastel.scene.failed``
event per failed scene (read back from Prefect's API); a benchmark regression emits
``pastel.benchmark.regression``. The automations of deploy/automations.yaml fire on exactly these events, by
Prefect's own trigger matching."""

import shutil

from flows.events import BENCHMARK_REGRESSION, SCENE_FAILED
from tests.helpers.events import automation, events_of_run, received


def test_failed_scenes_leave_a_completed_job_and_one_event_each(tiny_scene, tmp_path, prefect_harness):
    from prefect import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterFlowRunId, ArtifactFilterKey

    from flows.dataset import reconstruct_dataset
    from pastel_core.fileio.store import StoreSpec
    from pastel_core.jobs.dataset import DatasetJobConfig

    root = tmp_path / "dataset"
    shutil.copytree(tiny_scene, root / "a-good")
    shutil.copytree(tiny_scene, root / "b-broken")
    shutil.rmtree(root / "b-broken" / "depth")
    state = reconstruct_dataset(root=root, out=tmp_path / "out", store=StoreSpec(root=tmp_path / "store"),
                                job=DatasetJobConfig(until="ingest", scenes_at_once=2), return_state=True)
    assert state.is_completed()
    summary = state.result()
    assert [o.status.value for o in summary.scenes] == ["completed", "failed"]
    assert (tmp_path / "out" / "summary.json").is_file()

    with get_client(sync_client=True) as client:  # the job's progress in the UI: every scene finished
        (progress,) = client.read_artifacts(artifact_filter=ArtifactFilter(
            key=ArtifactFilterKey(any_=["dataset-dataset-progress"]),
            flow_run_id=ArtifactFilterFlowRunId(any_=[state.state_details.flow_run_id])))
    assert progress.type == "progress" and progress.data == 100.0

    (event,) = events_of_run(SCENE_FAILED, state.state_details.flow_run_id)
    assert event.resource.id == "pastel.scene.dataset.b-broken"
    assert event.payload["scene"] == "b-broken" and event.payload["stage"] == "ingest"
    assert "training depth is missing" in event.payload["error"]
    assert event.payload["run_dir"] == str(tmp_path / "out" / "b-broken")
    rule = automation("pastel-scene-failed")
    assert rule.trigger.covers(received(event))
    other = received(event).model_copy(update={"event": "pastel.scene.completed"})
    assert not rule.trigger.covers(other)
    assert not automation("pastel-benchmark-regression").trigger.covers(received(event))


def test_a_regressed_metric_emits_an_event_the_automation_catches(tmp_path, prefect_harness):
    from prefect import flow
    from prefect.context import get_run_context

    from flows.events import emit_regressions
    from pastel_core.artifacts.jobs import DatasetSummary
    from pastel_core.jobs.benchmark import DEFAULT_TOLERANCE, make_record

    def night(psnr: float, ssim: float) -> DatasetSummary:
        return DatasetSummary(root="/data/dycheck", started_at="2026-12-20T03:00:00+00:00", seconds=1.0,
                              scenes=(), mean_metrics={"psnr": psnr, "ssim": ssim})

    last = make_record("dycheck", "paper", {}, "1", "2026-12-19T03:00:00+00:00", night(17.0, 0.60), None,
                       DEFAULT_TOLERANCE)
    # psnr 0.5 dB worse (tolerance 0.2): a regression; ssim 0.005 worse (tolerance 0.01): not one
    tonight = make_record("dycheck", "paper", {}, "1", "2026-12-20T03:00:00+00:00", night(16.5, 0.595),
                          (tmp_path / "last.json", last), DEFAULT_TOLERANCE)

    @flow
    def nightly() -> object:
        assert emit_regressions(tonight) == 1
        return get_run_context().flow_run.id

    (event,) = events_of_run(BENCHMARK_REGRESSION, nightly())
    assert event.resource.id == "pastel.benchmark.dycheck.paper"
    assert event.payload["metric"] == "psnr"
    assert event.payload["previous"] == 17.0 and event.payload["current"] == 16.5
    assert event.payload["tolerance"] == 0.2 and event.payload["previous_record"] == str(tmp_path / "last.json")
    assert automation("pastel-benchmark-regression").trigger.covers(received(event))
    assert not automation("pastel-scene-failed").trigger.covers(received(event))
